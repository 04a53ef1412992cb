// `tetflow example OUT [--n N] [--jitter J] [--seed S]`: writes the example segmented mesh.
#include <cstdio>

#include "absl/strings/numbers.h"
#include "client/cpp/cli/cli_io.h"
#include "client/cpp/cli/command.h"
#include "core/mesh/example_meshes.h"

namespace tetflow::cli {
namespace {

int RunExample(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, {"help", "binary", "compress"});
  PhantomOptions o{.n = 16, .jitter = 0.15, .seed = 1};
  bool ok = p.positional.size() == 1 && !p.has("help");
  if (p.has("n")) ok &= absl::SimpleAtoi(p.get("n"), &o.n) && o.n >= 1 && o.n <= 400;
  if (p.has("jitter")) ok &= absl::SimpleAtod(p.get("jitter"), &o.jitter) && o.jitter >= 0;
  if (p.has("seed")) ok &= absl::SimpleAtoi(p.get("seed"), &o.seed);
  if (!ok) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow example OUT [--n N (1..400, default 16)] [--jitter J (voxel "
                 "sizes, default 0.15)] [--seed S]\n"
                 "A unit cube (label 1) with a ball (2) and a box on the face x = 1 (3), voxelized "
                 "into Kuhn tets: staircase interfaces, jittered vertices.\n");
    return p.has("help") ? kOk : kUsage;
  }
  const SegmentedMesh m = MakeVoxelPhantom(o);
  if (auto s = WriteMeshForCli(m, p.positional[0], p); !s.ok()) return ReportWriteError(s);
  std::fprintf(stderr, "tetflow: wrote %s (%zu vertices, %zu tets, 3 labels)\n",
               p.positional[0].c_str(), m.points.size(), m.tets.size());
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("example", "example OUT [--n N]", "write the example segmented mesh",
                         RunExample);

}  // namespace tetflow::cli
