#include "core/topology/legality.h"

#include <omp.h>

#include <algorithm>
#include <cmath>

#include "core/mesh/orientation.h"
#include "core/parallel/first_exception.h"
#include "core/parallel/keyed_sums.h"
#include "core/quality/tet_quality.h"

namespace tetflow::topology {

double NewTetQuality(const std::vector<Vec3>& p, const Tet& t, FlipMeasure measure,
                     double worth) {
  const Vec3 &a = p[t[0]], &b = p[t[1]], &c = p[t[2]], &d = p[t[3]];
  if (worth == kRefused || measure == FlipMeasure::kTargets) {  // (kTargets may exceed Q)
    if (CertainOrientation(a, b, c, d) <= 0) return kRefused;
    const double m = TetFlipMeasure(measure, a, b, c, d);
    return worth == kRefused || m > worth ? m : kRefused;
  }
  // kQ and kQDihedral (min(Q, S)) are at most Q; where Q is above `worth`, the same arithmetic
  // as TetFlipMeasure.
  const double q = LiuJoeQ(a, b, c, d);
  if (!(q > worth)) return kRefused;
  if (CertainOrientation(a, b, c, d) <= 0) return kRefused;
  if (measure == FlipMeasure::kQ) return q;
  const double m = DihedralScore(a, b, c, d, q);
  return m > worth ? m : kRefused;
}

const char* OpName(Op op) {
  switch (op) {
    case Op::kNone: return "none";
    case Op::kFlip23: return "flip23";
    case Op::kFlip32: return "flip32";
    case Op::kFlip44: return "flip44";
    case Op::kFlip22: return "flip22";
    case Op::kEdgeRemoval: return "edge_removal";
    case Op::kInterfaceEdgeRemoval: return "interface_edge_removal";
    case Op::kBoundaryEdgeRemoval: return "boundary_edge_removal";
    case Op::kInterfaceSliverRemoval: return "interface_sliver_removal";
    case Op::kBoundarySliverRemoval: return "boundary_sliver_removal";
    case Op::kMultiFaceRemoval: return "multi_face_removal";
  }
  return "?";
}

void VolumeBudget::Init(const MutableMesh& m, double relative) {
  const int64_t n = m.num_slots();
  // The labels present, sorted: each thread lists those of its range of slots (an entry where
  // the label is none of the last few listed), sorted and without repeats, and the lists are
  // merged.
  const int threads = n > 16384 ? std::max(1, omp_get_max_threads()) : 1;
  std::vector<std::vector<int32_t>> seen(threads);
  FirstException ex;  // the lists allocate (core/parallel/first_exception.h)
#pragma omp parallel for schedule(static, 1) num_threads(threads)
  for (int k = 0; k < threads; ++k) ex.Run([&] {
    std::vector<int32_t>& l = seen[k];
    constexpr int kRecent = 8;
    int32_t recent[kRecent];
    int n_recent = 0;
    for (int64_t t = n * k / threads; t < n * (k + 1) / threads; ++t) {
      if (!m.alive(int32_t(t))) continue;
      const int32_t label = m.label(int32_t(t));
      int32_t* const end = recent + std::min(n_recent, kRecent);
      if (std::find(recent, end, label) != end) continue;
      l.push_back(label);
      recent[n_recent++ % kRecent] = label;
    }
    std::sort(l.begin(), l.end());
    l.erase(std::unique(l.begin(), l.end()), l.end());
  });
  ex.RethrowIfAny();
  labels_.clear();
  for (const auto& l : seen) labels_.insert(labels_.end(), l.begin(), l.end());
  std::sort(labels_.begin(), labels_.end());
  labels_.erase(std::unique(labels_.begin(), labels_.end()), labels_.end());
  // Each label's volume, its tets' signed volumes summed in slot order (the budget is a fraction
  // of it, so its rounding decides operations): the volumes in parallel, each label's sum by one
  // thread (core/parallel/keyed_sums.h), the same at any thread count.
  // (Each tet's label index once, here: the sums' threads each read every key.)
  std::vector<double> tet_volume(n);
  std::vector<int32_t> key(n);
#pragma omp parallel for schedule(static) if (n > 16384)
  for (int64_t i = 0; i < n; ++i) {
    const int32_t t = int32_t(i);
    key[i] = -1;
    if (!m.alive(t)) continue;
    const Tet& v = m.tet(t);
    const auto& p = m.points();
    tet_volume[i] = SignedVolume(p[v[0]], p[v[1]], p[v[2]], p[v[3]]);
    key[i] = Index(m.label(t));
  }
  const std::vector<double> volume = KeyedSumsInOrder(
      [&](int64_t i) { return key[i]; }, tet_volume.data(), n, int32_t(labels_.size()));
  budget_.resize(volume.size());
  for (size_t i = 0; i < volume.size(); ++i) budget_[i] = relative * std::abs(volume[i]);
  net_.assign(volume.size(), 0.0);
}

int VolumeBudget::Index(int32_t label) const {
  auto it = std::lower_bound(labels_.begin(), labels_.end(), label);
  return it != labels_.end() && *it == label ? static_cast<int>(it - labels_.begin()) : -1;
}

bool VolumeBudget::Allows(int32_t label, double delta) const {
  const int i = Index(label);
  if (i < 0) return false;
  return std::abs(net_[i] + delta) <= budget_[i];
}

void VolumeBudget::Apply(int32_t label, double delta) {
  const int i = Index(label);
  if (i >= 0) net_[i] += delta;
}

double VolumeBudget::net_change(int32_t label) const {
  const int i = Index(label);
  return i < 0 ? 0.0 : net_[i];
}

double VolumeBudget::budget(int32_t label) const {
  const int i = Index(label);
  return i < 0 ? 0.0 : budget_[i];
}

bool TrianglesCoplanar(const FlipContext& ctx, const SideTriangle* tris, int n) {
  return TrianglesWithinAngle(ctx, tris, n, ctx.cos_coplanar);
}

namespace {

// Whether the wedge (a, b, c, d) of tris[0] = (a, b, c), tris[1] = (a, b, d) is thin: the
// distance between the lines ab and cd at most `factor` x its mean edge length.
bool WedgeThin(const FlipContext& ctx, const SideTriangle* tris, double factor) {
  const auto& p = ctx.mesh->points();
  const Vec3 &a = p[tris[0].p], &b = p[tris[0].q], &c = p[tris[0].r], &d = p[tris[1].r];
  const double cross = (b - a).cross(d - c).norm();
  if (!(cross > 0)) return false;
  const double gap = 6.0 * std::abs(SignedVolume(a, b, c, d)) / cross;
  const double mean_edge = ((b - a).norm() + (c - a).norm() + (d - a).norm() + (c - b).norm() +
                            (d - b).norm() + (d - c).norm()) / 6.0;
  return gap <= factor * mean_edge;
}

}  // namespace

bool SurfaceChangeAllowed(const FlipContext& ctx, const SideTriangle* tris) {
  if (TrianglesWithinAngle(ctx, tris, 4, ctx.cos_coplanar)) return true;
  if (!(ctx.thin_wedge_gap > 0) || !TrianglesWithinAngle(ctx, tris, 4, ctx.cos_thin_wedge))
    return false;
  return WedgeThin(ctx, tris, ctx.thin_wedge_gap);
}

bool SliverUnbendAllowed(const FlipContext& ctx, const SideTriangle* tris) {
  if (!(ctx.thin_wedge_gap > 0)) return false;
  // Both old triangles proper (a degenerate one says nothing), the old pair bent past the
  // thin-wedge angle, the new pair within it.
  if (!TrianglesWithinAngle(ctx, tris, 1, 1.0) || !TrianglesWithinAngle(ctx, tris + 1, 1, 1.0))
    return false;
  if (TrianglesWithinAngle(ctx, tris, 2, ctx.cos_thin_wedge)) return false;
  if (!TrianglesWithinAngle(ctx, tris + 2, 2, ctx.cos_thin_wedge)) return false;
  const bool folded = !TrianglesWithinAngle(ctx, tris, 2, 0.0);
  return WedgeThin(ctx, tris, (folded ? kFoldGapFactor : 1.0) * ctx.thin_wedge_gap);
}

bool TrianglesWithinAngle(const FlipContext& ctx, const SideTriangle* tris, int n,
                          double cos_max) {
  const auto& p = ctx.mesh->points();
  std::array<Vec3, 8> nrm;
  if (n > 8) return false;
  for (int i = 0; i < n; ++i) {
    const Vec3& a = p[tris[i].p];
    Vec3 v = (p[tris[i].q] - a).cross(p[tris[i].r] - a);
    const double len = v.norm();
    if (!(len > 0)) return false;
    v /= len;
    const double side = v.dot(p[tris[i].side] - a);
    if (!(side != 0)) return false;
    nrm[i] = (side > 0) != tris[i].away ? v : Vec3(-v);
  }
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      if (nrm[i].dot(nrm[j]) < cos_max) return false;
  return true;
}

bool CheckVolumeBudget(const FlipContext& ctx, Candidate* c) {
  const auto& p = ctx.mesh->points();
  auto vol = [&](const Tet& v) { return SignedVolume(p[v[0]], p[v[1]], p[v[2]], p[v[3]]); };
  c->n_vol = 0;
  auto add = [&](int32_t label, double dv) {
    for (int i = 0; i < c->n_vol; ++i)
      if (c->vol_label[i] == label) {
        c->vol_delta[i] += dv;
        return true;
      }
    if (c->n_vol >= 2) return false;
    c->vol_label[c->n_vol] = label;
    c->vol_delta[c->n_vol++] = dv;
    return true;
  };
  for (int i = 0; i < c->n_old; ++i)
    if (!add(ctx.mesh->label(c->old_tets[i]), -vol(ctx.mesh->tet(c->old_tets[i])))) return false;
  for (int i = 0; i < c->n_new; ++i)
    if (!add(c->new_labels[i], vol(c->new_tets[i]))) return false;
  if (ctx.budget == nullptr) return true;
  for (int i = 0; i < c->n_vol; ++i) {
    const bool allowed = ctx.budget->Allows(c->vol_label[i], c->vol_delta[i]);
    if (ctx.budget_log) ctx.budget_log->push_back({c->vol_label[i], c->vol_delta[i], allowed});
    if (!allowed) return false;
  }
  return true;
}

}  // namespace tetflow::topology
