// `tetflow improve IN OUT --server ADDR [options]`: submit, watch, fetch in one go, with the same
// output as the local `improve`. Registered as the verb "improve-remote"; the local `improve`
// delegates to it when given --server (see client/cpp/README.md).
#pragma once

#include <string>
#include <vector>

namespace tetflow::cli {

// `args` as given to `improve` (after the verb), --server among them.
int RunRemoteImprove(const std::vector<std::string>& args);

}  // namespace tetflow::cli
