// `tetflow convert IN OUT`: convert between mesh formats, labels kept bit-exactly.
#include <cstdio>

#include "client/cpp/cli/cli_io.h"
#include "client/cpp/cli/command.h"

namespace tetflow::cli {
namespace {

int RunConvert(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, {"allow-degenerate", "binary", "compress", "help"});
  if (p.has("help") || p.positional.size() != 2) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow convert IN OUT [--format IN_FORMAT] [--out-format OUT_FORMAT] "
                 "[--binary] [--compress] [--allow-degenerate]\n"
                 "formats: mesh meshb msh msh2 msh4 vtu vtk tetgen (from the extension by "
                 "default; .gz on any)\n");
    return p.has("help") ? kOk : kUsage;
  }
  auto mesh = ReadMeshForCli(p.positional[0], p);
  if (!mesh.ok()) return ReportReadError(mesh.status());
  if (auto s = WriteMeshForCli(*mesh, p.positional[1], p); !s.ok()) return ReportWriteError(s);
  std::fprintf(stderr, "tetflow: wrote %s (%zu vertices, %zu tets)\n", p.positional[1].c_str(),
               mesh->points.size(), mesh->tets.size());
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("convert", "convert IN OUT", "convert between mesh formats", RunConvert);

}  // namespace tetflow::cli
