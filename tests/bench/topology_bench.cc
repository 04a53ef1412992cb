// What topological improvement alone does to a mesh: figures before / after, operation counts,
// time, and the independent invariant check (CompareTopology).
//   topology_bench IN [OUT] [--passes N] [--threshold Q] [--coplanar DEG] [--budget REL]
//                  [--no-edge-removal] [--no-interface-flips] [--feature DEG]
// Build: add `add_executable(topology_bench topology_bench.cc)` +
// `target_link_libraries(topology_bench PRIVATE tetflow_core)` to tests/bench/CMakeLists.txt.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/interfaces/interface_structure.h"
#include "core/io/mesh_io.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/orientation.h"
#include "core/quality/stats.h"
#include "core/quality/tet_quality.h"
#include "core/topology/invariants.h"
#include "core/topology/topology.h"

using namespace tetflow;

namespace {

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Where the remaining bad tets are: by how many of their faces lie on an interface or the
// exterior, and how many of their vertices are not interior.
void BadTetCensus(const SegmentedMesh& m, const InterfaceStructure& iface, double q_bad) {
  auto nb = BuildTetNeighbors(m);
  if (!nb.ok()) return;
  int64_t by_faces[5] = {0}, by_verts[5] = {0}, total = 0;
  for (size_t t = 0; t < m.tets.size(); ++t) {
    if (!(TetQ(m, t) < q_bad)) continue;
    ++total;
    int f = 0, v = 0;
    for (int i = 0; i < 4; ++i) {
      const int32_t n = (*nb)[t][i];
      if (n == kNoTet || m.labels[n] != m.labels[t]) ++f;
      if (!iface.vertex_class.empty() && iface.vertex_class[m.tets[t][i]] != VertexClass::kInterior) ++v;
    }
    ++by_faces[f];
    ++by_verts[v];
  }
  std::printf("  tets with Q < %.2f: %lld; by surface faces 0..4: %lld %lld %lld %lld %lld; "
              "by non-interior vertices 0..4: %lld %lld %lld %lld %lld\n",
              q_bad, (long long)total, (long long)by_faces[0], (long long)by_faces[1],
              (long long)by_faces[2], (long long)by_faces[3], (long long)by_faces[4],
              (long long)by_verts[0], (long long)by_verts[1], (long long)by_verts[2],
              (long long)by_verts[3], (long long)by_verts[4]);
}

}  // namespace

int main(int argc, char** argv) {
  std::string in, out;
  TopologyOptions o;
  double feature = 45;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() { return i + 1 < argc ? std::atof(argv[++i]) : 0.0; };
    if (a == "--passes") o.passes = static_cast<int>(next());
    else if (a == "--threshold") o.quality_threshold = next();
    else if (a == "--coplanar") o.coplanar_angle_deg = next();
    else if (a == "--budget") o.max_volume_change = next();
    else if (a == "--feature") feature = next();
    else if (a == "--no-edge-removal") o.edge_removal = false;
    else if (a == "--no-interface-flips") o.interface_flips = false;
    else if (in.empty()) in = a;
    else out = a;
  }
  if (in.empty()) {
    std::fprintf(stderr, "usage: topology_bench IN [OUT] [--passes N] [--threshold Q] "
                         "[--coplanar DEG] [--budget REL] [--no-edge-removal] "
                         "[--no-interface-flips] [--feature DEG]\n");
    return 2;
  }
  auto read = ReadMesh(in);
  if (!read.ok()) {
    std::fprintf(stderr, "%s\n", std::string(read.status().message()).c_str());
    return 3;
  }
  SegmentedMesh m = std::move(*read);
  const SegmentedMesh before = m;
  auto t0 = std::chrono::steady_clock::now();
  auto nb = BuildTetNeighbors(m);
  auto iface = BuildInterfaceStructure(m, *nb, feature);
  if (!iface.ok()) {
    std::fprintf(stderr, "%s\n", std::string(iface.status().message()).c_str());
    return 3;
  }
  const double t_iface = Seconds(t0);
  std::printf("%s\n  before: %s\n", in.c_str(), StatsOneLine(ComputeStats(m)).c_str());
  BadTetCensus(m, *iface, 0.2);
  t0 = std::chrono::steady_clock::now();
  auto r = ImproveTopology(m, *iface, o);
  const double t_topo = Seconds(t0);
  if (!r.ok()) {
    std::fprintf(stderr, "%s\n", std::string(r.status().message()).c_str());
    return 10;
  }
  const QualityStats s = ComputeStats(m);
  std::printf("  after:  %s\n", StatsOneLine(s).c_str());
  std::printf("  q_bins [%lld %lld %lld %lld %lld], min dihedral <5/<10/<15/<20: %lld/%lld/%lld/%lld, "
              ">160: %lld\n",
              (long long)s.q_bins[0], (long long)s.q_bins[1], (long long)s.q_bins[2],
              (long long)s.q_bins[3], (long long)s.q_bins[4], (long long)s.min_dihedral_below[0],
              (long long)s.min_dihedral_below[1], (long long)s.min_dihedral_below[2],
              (long long)s.min_dihedral_below[3], (long long)s.max_dihedral_above_160);
  BadTetCensus(m, *iface, 0.2);
  std::printf("  ops:");
  for (const auto& [k, v] : r->counters) std::printf(" %s=%lld", k.c_str(), (long long)v);
  std::printf("\n  time: interface structure %.2f s, topology %.2f s (threshold %.2f, passes %d, "
              "coplanar %.1f deg, budget %.1e)\n",
              t_iface, t_topo, o.quality_threshold, o.passes, o.coplanar_angle_deg,
              o.max_volume_change);
  t0 = std::chrono::steady_clock::now();
  auto inv = topology::CompareTopology(before, m, *iface);
  if (!inv.ok()) {
    std::printf("  CHECK FAILED: %s\n", std::string(inv.status().message()).c_str());
    return 1;
  }
  const std::string v = inv->Violations(o.max_volume_change * (1 + 1e-9) + 1e-12);
  std::printf("  check (%.2f s): %s; max label volume change %.3g, max patch-pair area change %.3g, "
              "new interface triangles %lld (max angle to an input one %.3f deg)\n",
              Seconds(t0), v.empty() ? "all invariants hold" : v.c_str(),
              inv->max_relative_volume_change, inv->max_relative_area_change,
              (long long)inv->interface_triangles_new, inv->max_new_triangle_angle_deg);
  if (!out.empty()) {
    absl::Status w = WriteMesh(m, out);
    if (!w.ok()) {
      std::fprintf(stderr, "%s\n", std::string(w.message()).c_str());
      return 4;
    }
  }
  return v.empty() ? 0 : 1;
}
