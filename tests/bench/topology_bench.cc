// What topological improvement alone does to a mesh: figures before / after, operation counts,
// time, and the independent invariant check (CompareTopology).
//   topology_bench IN|grid:N [OUT] [--passes N] [--threshold Q] [--coplanar DEG] [--budget REL]
//                  [--no-edge-removal] [--no-interface-flips] [--feature DEG] [--q-measure]
//                  [--worst-first] [--thin-angle DEG] [--thin-gap FRACTION] [--worst K]
//                  [--smooth-threshold M]
// --smooth-threshold: composite operations (an operation, then one interior vertex moved) for
// tets below measure M (0: off, vertices never move).
// --q-measure ranks by Liu-Joe Q alone (the paper); --worst K lists the K worst tets left, with
// their vertex classes, interface faces, edge rings and the best operation found for each
// (run it with --passes 0 on a finished `tetflow improve` output to see what is left).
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
#include "core/mesh/example_meshes.h"
#include "core/mesh/orientation.h"
#include "core/quality/stats.h"
#include "core/quality/tet_quality.h"
#include "core/topology/invariants.h"
#include "core/topology/topology.h"
#include "core/topology/worst_tets.h"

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

// "grid:N": an N^3 Kuhn grid of 6 N^3 tets, labels split by the planes x = N/2 and y = N/2
// (for x > N/2), every vertex moved at random (fixed seed) by up to 0.25 within the planes it
// lies on, so the interfaces stay flat: a synthetic stand-in for corpus-scale inputs.
SegmentedMesh Grid(int n) {
  const int h = n / 2;
  SegmentedMesh m =
      MakeLabeledGrid(n, 1.0, [h](int i, int j, int) { return i < h ? 1 : (j < h ? 2 : 3); });
  uint64_t state = 12345;
  auto rnd = [&]() {  // splitmix64 -> [-0.25, 0.25]
    uint64_t z = (state += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return 0.5 * (double((z ^ (z >> 31)) >> 11) / double(1ull << 53)) - 0.25;
  };
  for (Vec3& p : m.points) {
    const bool fx = p.x() == 0 || p.x() == n || p.x() == h;
    const bool fy = p.y() == 0 || p.y() == n || (p.y() == h && p.x() >= h);
    const bool fz = p.z() == 0 || p.z() == n;
    const double dx = rnd(), dy = rnd(), dz = rnd();
    if (int(fx) + int(fy) + int(fz) >= 2) continue;
    if (!fx) p.x() += dx;
    if (!fy) p.y() += dy;
    if (!fz) p.z() += dz;
  }
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  std::string in, out;
  TopologyOptions o;
  double feature = 45;
  int worst = 0;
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
    else if (a == "--q-measure") o.dihedral_measure = false;
    else if (a == "--worst-first") o.worst_first = true;
    else if (a == "--thin-angle") o.thin_wedge_angle_deg = next();
    else if (a == "--thin-gap") o.thin_wedge_gap = next();
    else if (a == "--worst") worst = static_cast<int>(next());
    else if (a == "--smooth-threshold") o.flip_and_smooth_threshold = next();
    else if (in.empty()) in = a;
    else out = a;
  }
  if (in.empty()) {
    std::fprintf(stderr, "usage: topology_bench IN [OUT] [--passes N] [--threshold Q] "
                         "[--coplanar DEG] [--budget REL] [--no-edge-removal] "
                         "[--no-interface-flips] [--feature DEG]\n");
    return 2;
  }
  SegmentedMesh m;
  if (in.rfind("grid:", 0) == 0) {
    m = Grid(std::atoi(in.c_str() + 5));
  } else {
    auto read = ReadMesh(in);
    if (!read.ok()) {
      std::fprintf(stderr, "%s\n", std::string(read.status().message()).c_str());
      return 3;
    }
    m = std::move(*read);
  }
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
  if (worst > 0) {
    auto w = topology::DescribeWorstTets(m, *iface, o, worst);
    std::printf("  worst %d tets (classes i/s/c/f; faces: . same label, Ln other label, ext; "
                "edges: ring size, o open, xN label changes, C curve):\n%s",
                worst, w.ok() ? w->c_str() : std::string(w.status().message()).c_str());
  }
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
