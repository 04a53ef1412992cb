#include "core/topology/worst_tets.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/quality/tet_quality.h"
#include "core/topology/edge_ring.h"
#include "core/topology/flip_and_smooth.h"
#include "core/topology/legality.h"
#include "core/topology/mutable_mesh.h"
#include "core/topology/sweep.h"

namespace tetflow::topology {

absl::StatusOr<std::string> DescribeWorstTets(const SegmentedMesh& mesh,
                                              const InterfaceStructure& iface,
                                              const TopologyOptions& options, int count) {
  auto built = MutableMesh::Build(
      mesh, options.dihedral_measure ? FlipMeasure::kQDihedral : FlipMeasure::kQ);
  if (!built.ok()) return built.status();
  const MutableMesh& m = *built;
  FlipContext ctx = MakeFlipContext(m, iface, options);
  VolumeBudget budget;
  budget.Init(m, options.max_volume_change);
  ctx.budget = &budget;

  std::vector<std::pair<double, int32_t>> order;
  for (int32_t t = 0; t < m.num_slots(); ++t) order.push_back({m.quality(t), t});
  const size_t k = std::min<size_t>(std::max(count, 0), order.size());
  std::partial_sort(order.begin(), order.begin() + k, order.end());
  static const char kClass[] = "iscf";
  std::map<std::string, int> tally;
  std::vector<Candidate> all;
  std::string out;
  const auto& p = m.points();
  for (size_t i = 0; i < k; ++i) {
    const int32_t t = order[i].second;
    const Tet& v = m.tet(t);
    const auto dih = DihedralMinMax(p[v[0]], p[v[1]], p[v[2]], p[v[3]]);
    std::string classes, faces, edges;
    int n_iface_faces = 0, n_nonint = 0;
    for (int j = 0; j < 4; ++j) {
      const char c = iface.vertex_class.empty() ? '?' : kClass[int(iface.vertex_class[v[j]])];
      classes += c;
      n_nonint += c != 'i';
      const int32_t n = m.neighbor(t, j);
      if (n == kNoTet) {
        faces += " ext";
        ++n_iface_faces;
      } else if (m.label(n) != m.label(t)) {
        faces += absl::StrCat(" L", m.label(n));
        ++n_iface_faces;
      } else {
        faces += " .";
      }
    }
    for (const auto& e : kTetEdges) {
      EdgeRing ring;
      const bool curve = iface.is_curve_edge(v[e[0]], v[e[1]]);
      if (!WalkEdgeRing(m, t, e[0], e[1], &ring)) {
        edges += " >12";
        continue;
      }
      int changes = 0;
      for (int s = 0; s < ring.nt; ++s)
        if (ring.closed ? m.label(ring.tets[s]) != m.label(ring.tets[(s + ring.nt - 1) % ring.nt])
                        : s > 0 && m.label(ring.tets[s]) != m.label(ring.tets[s - 1]))
          ++changes;
      edges += absl::StrCat(" ", ring.closed ? "" : "o", ring.nt, changes ? absl::StrCat("x", changes) : "",
                            curve ? "C" : "");
    }
    Candidate best;
    BestOperation(ctx, t, &best, &all);
    const std::string op = best.op == Op::kNone ? "none" : OpName(best.op);
    // The best composite (an operation, then one interior vertex moved), whatever it gives.
    std::string composite = "none";
    SmoothedCandidate sc;
    if (BestFlipAndSmooth(ctx, all, kRefused, &sc))
      composite = absl::StrFormat("%s+v%d %.4f", OpName(sc.op.op), sc.vertex, sc.min_q);
    absl::StrAppendFormat(&out,
                          "  tet %d L%d measure %.4f Q %.4f dih %.2f..%.2f classes %s faces%s "
                          "edges%s best %s %.4f composite %s\n",
                          t, m.label(t), m.quality(t), LiuJoeQ(p[v[0]], p[v[1]], p[v[2]], p[v[3]]),
                          dih.min * 180 / M_PI, dih.max * 180 / M_PI, classes, faces, edges, op,
                          best.op == Op::kNone ? 0.0 : best.min_q, composite);
    ++tally[absl::StrCat(n_nonint, " non-interior vertices, ", n_iface_faces, " interface faces")];
  }
  for (const auto& [what, n] : tally) absl::StrAppendFormat(&out, "  %4d x %s\n", n, what);
  return out;
}

}  // namespace tetflow::topology
