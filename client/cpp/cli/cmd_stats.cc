// `tetflow stats FILE [--json] [--format F] [--allow-degenerate]`: the statistics record.
#include <chrono>
#include <cstdio>
#include <iostream>

#include "client/cpp/cli/command.h"
#include "client/cpp/cli/cli_io.h"
#include "core/quality/stats.h"

namespace tetflow::cli {
namespace {

int RunStats(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, {"json", "allow-degenerate", "help", "no-histogram"});
  if (p.has("help") || p.positional.size() != 1) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow stats FILE [--json] [--no-histogram] [--format FORMAT] "
                 "[--allow-degenerate]\n");
    return p.has("help") ? kOk : kUsage;
  }
  auto mesh = ReadMeshForCli(p.positional[0], p);
  if (!mesh.ok()) return ReportReadError(mesh.status());
  const auto t0 = std::chrono::steady_clock::now();
  const QualityStats s = ComputeStats(*mesh);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (p.has("json")) {
    auto j = StatsToJson(s, !p.has("no-histogram"));
    j["file"] = p.positional[0];
    j["stats_seconds"] = secs;
    std::cout << j.dump(1) << "\n";
  } else {
    std::cout << p.positional[0] << "\n" << StatsToText(s);
  }
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("stats", "stats FILE [--json]", "print the quality and interface statistics",
                         RunStats);

}  // namespace tetflow::cli
