// `tetflow flip IN OUT`: topological improvement alone (paper §3.6: flips, edge removal,
// Algorithm 1), no vertex moved. Prints the figures before and after, the operation counts and
// the independent invariant check; exit code kInternal if an invariant fails.
#include <chrono>
#include <cstdio>
#include <cstdlib>

#include "client/cpp/cli/cli_io.h"
#include "client/cpp/cli/command.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/quality/stats.h"
#include "core/topology/invariants.h"
#include "core/topology/topology.h"

namespace tetflow::cli {
namespace {

int RunFlip(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, {"allow-degenerate", "binary", "compress", "help",
                                  "no-edge-removal", "no-interface-flips", "no-check"});
  if (p.has("help") || p.positional.size() != 2) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow flip IN OUT [--passes N] [--threshold Q] [--coplanar-angle DEG] "
                 "[--max-volume-change REL] [--feature-angle DEG] [--no-edge-removal] "
                 "[--no-interface-flips] [--no-check] [--format F] [--out-format F]\n");
    return p.has("help") ? kOk : kUsage;
  }
  TopologyOptions o;
  double feature = 45;
  char* end = nullptr;
  auto num = [&](const char* name, double* out) {
    if (!p.has(name)) return true;
    const std::string v = p.get(name);
    *out = std::strtod(v.c_str(), &end);
    if (v.empty() || *end != '\0') {
      std::fprintf(stderr, "tetflow: --%s %s: not a number\n", name, v.c_str());
      return false;
    }
    return true;
  };
  double passes = o.passes;
  if (!num("passes", &passes) || !num("threshold", &o.quality_threshold) ||
      !num("coplanar-angle", &o.coplanar_angle_deg) ||
      !num("max-volume-change", &o.max_volume_change) || !num("feature-angle", &feature))
    return kUsage;
  o.passes = static_cast<int>(passes);
  o.edge_removal = !p.has("no-edge-removal");
  o.interface_flips = !p.has("no-interface-flips");

  auto mesh = ReadMeshForCli(p.positional[0], p);
  if (!mesh.ok()) return ReportReadError(mesh.status());
  const SegmentedMesh before = *mesh;
  auto nb = BuildTetNeighbors(*mesh);
  if (!nb.ok()) return ReportReadError(nb.status());
  auto iface = BuildInterfaceStructure(*mesh, *nb, feature);
  if (!iface.ok()) return ReportReadError(iface.status());
  std::printf("before: %s\n", StatsOneLine(ComputeStats(*mesh, &*nb)).c_str());
  const auto t0 = std::chrono::steady_clock::now();
  auto r = ImproveTopology(*mesh, *iface, o);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!r.ok()) {
    std::fprintf(stderr, "tetflow: %s\n", std::string(r.status().message()).c_str());
    return r.status().code() == absl::StatusCode::kInvalidArgument ? kBadInput : kInternal;
  }
  std::printf("after:  %s\n", StatsOneLine(ComputeStats(*mesh)).c_str());
  std::printf("ops (%.2f s):", secs);
  for (const auto& [k, v] : r->counters) std::printf(" %s=%lld", k.c_str(), (long long)v);
  std::printf("\n");
  int rc = kOk;
  if (!p.has("no-check")) {
    auto inv = topology::CompareTopology(before, *mesh, *iface);
    if (!inv.ok()) {
      std::printf("check: FAILED: %s\n", std::string(inv.status().message()).c_str());
      rc = kInternal;
    } else {
      const std::string v = inv->Violations(o.max_volume_change * (1 + 1e-9) + 1e-12);
      std::printf("check: %s; max label volume change %.3g, new interface triangles %lld "
                  "(max angle to an input one %.3f deg)\n",
                  v.empty() ? "all invariants hold" : v.c_str(), inv->max_relative_volume_change,
                  (long long)inv->interface_triangles_new, inv->max_new_triangle_angle_deg);
      if (!v.empty()) rc = kInternal;
    }
  }
  if (auto s = WriteMeshForCli(*mesh, p.positional[1], p); !s.ok()) return ReportWriteError(s);
  return rc;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("flip", "flip IN OUT", "topological improvement alone (flips, edge removal)",
                         RunFlip);

}  // namespace tetflow::cli
