#include "core/geometry/move_guard.h"
#include "core/geometry/input_coverage.h"
#include "core/quality/dihedral_floor.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>
#include <omp.h>

#include "core/mesh/cancellable_setup.h"
#include "core/mesh/orientation.h"
#include "core/parallel/first_exception.h"
#include "core/parallel/keyed_sums.h"
#include "core/quality/tet_quality.h"

namespace tetflow {

double TriangleQuality(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double s = (b - a).squaredNorm() + (c - b).squaredNorm() + (a - c).squaredNorm();
  if (!(s > 0)) return 0;
  return 2.0 * std::sqrt(3.0) * (b - a).cross(c - a).norm() / s;  // 4 sqrt(3) A / sum e^2
}

absl::StatusOr<GeomContext> MakeGeomContext(SegmentedMesh& mesh, double feature_angle_deg,
                                            double max_distance, double q_floor, int threads,
                                            const std::function<bool()>& cancelled,
                                            TetNeighbors* neighbors_out) {
  GeomContext ctx;
  ctx.mesh = &mesh;
  ctx.surface_only = mesh.is_surface_only();
  ctx.threads = std::max(threads, 1);
  ctx.q_floor = q_floor;
  ctx.max_distance = max_distance;
  ctx.cancelled = cancelled;
  auto stop = [&] { return cancelled && cancelled(); };
  const auto kCancelled = [] { return absl::CancelledError("MakeGeomContext: cancelled while setting up"); };
  InterfaceStructure iface;
  if (ctx.surface_only) {
    auto s = BuildSurfaceInterfaceStructure(mesh, feature_angle_deg, cancelled);
    if (!s.ok()) return s.status();
    iface = std::move(*s);
  } else {
    auto nb = BuildTetNeighbors(mesh, nullptr, cancelled);
    if (!nb.ok()) return nb.status();
    if (stop()) return kCancelled();
    auto s = BuildInterfaceStructure(mesh, *nb, feature_angle_deg, cancelled);
    if (!s.ok()) return s.status();
    iface = std::move(*s);
    if (neighbors_out) *neighbors_out = std::move(*nb);
  }
  if (stop()) return kCancelled();
  ctx.original = OriginalInterface(mesh.points, iface);
  if (stop()) return kCancelled();
  ctx.orig_patch = iface.vertex_patch;
  ctx.orig_curve = iface.vertex_curve;
  ctx.hint.assign(mesh.points.size(), -1);
  for (size_t v = 0; v < mesh.points.size(); ++v) {
    if (iface.vertex_class[v] == VertexClass::kSurface) ctx.hint[v] = ctx.original.PatchHint(int32_t(v));
    if (iface.vertex_class[v] == VertexClass::kCurve) ctx.hint[v] = ctx.original.CurveHint(int32_t(v));
  }
  if (ctx.surface_only) {
    ctx.original_tri_normal.resize(iface.triangles.size());
    for (size_t t = 0; t < iface.triangles.size(); ++t) {
      const Tri& tr = iface.triangles[t];
      ctx.original_tri_normal[t] =
          (mesh.points[tr[1]] - mesh.points[tr[0]]).cross(mesh.points[tr[2]] - mesh.points[tr[0]]);
    }
  }
  ctx.iface = std::move(iface);
  if (stop() || !ctx.Refresh()) return kCancelled();
  return ctx;
}

bool GeomContext::Refresh() {
  const size_t n = mesh->points.size();
  interior_key.clear();
  interior_snapshot.clear();
  interior_settled.clear();
  if (!surface_only) {
    auto built = BuildVertexTets(*mesh, cancelled);
    if (!built.ok()) return false;  // only when cancelled
    vt = std::move(*built);
  }
  if (cancelled && cancelled()) return false;
  vtri_offsets.assign(n + 1, 0);
  for (const Tri& t : iface.triangles)
    for (int32_t v : t) ++vtri_offsets[v + 1];
  for (size_t v = 0; v < n; ++v) vtri_offsets[v + 1] += vtri_offsets[v];
  vtri.resize(vtri_offsets[n]);
  {
    std::vector<int64_t> fill(vtri_offsets.begin(), vtri_offsets.end() - 1);
    for (int32_t t = 0; t < int32_t(iface.triangles.size()); ++t)
      for (int32_t v : iface.triangles[t]) vtri[fill[v]++] = t;
  }
  // Greedy colouring in vertex order (deterministic): a movable vertex takes the lowest colour
  // that no earlier movable vertex sharing an element with it has. Those earlier neighbours are
  // gathered first, in parallel by blocks of vertices (sorted, without repeats); one thread then
  // colours in vertex order reading only them: the same colours as one pass over the stars.
  constexpr int64_t kColourBlock = 2048;
  const int64_t nblocks = (int64_t(n) + kColourBlock - 1) / kColourBlock;
  struct EarlierNeighbours {
    std::vector<int32_t> end;   // per vertex of the block: where its list ends in `list`
    std::vector<int32_t> list;
  };
  std::vector<EarlierNeighbours> earlier(nblocks);
  // Groups of blocks between cancellation polls (a group is well under a second on one thread).
  constexpr int64_t kGroup = 64;
  for (int64_t g0 = 0; g0 < nblocks; g0 += kGroup) {
    if (cancelled && cancelled()) {
      colours.clear();
      return false;
    }
    const int64_t g1 = std::min(nblocks, g0 + kGroup);
    FirstException ex;  // the lists allocate (core/parallel/first_exception.h)
#pragma omp parallel for schedule(dynamic, 4) num_threads(threads) if (g1 - g0 > 1)
    for (int64_t b = g0; b < g1; ++b) ex.Run([&] {
      EarlierNeighbours& e = earlier[b];
      const int32_t v0 = int32_t(b * kColourBlock), v1 = int32_t(std::min<int64_t>(n, (b + 1) * kColourBlock));
      e.end.resize(v1 - v0);
      for (int32_t v = v0; v < v1; ++v) {
        const size_t first = e.list.size();
        if (movable(v)) {
          auto add = [&](int32_t u) {
            if (u < v && movable(u)) e.list.push_back(u);
          };
          if (!surface_only)
            for (int32_t t : vt.of(v))
              for (int32_t u : mesh->tets[t]) add(u);
          for (int32_t t : tris_of(v))
            for (int32_t u : iface.triangles[t]) add(u);
          std::sort(e.list.begin() + first, e.list.end());
          e.list.erase(std::unique(e.list.begin() + first, e.list.end()), e.list.end());
        }
        e.end[v - v0] = int32_t(e.list.size());
      }
    });
    ex.RethrowIfAny();
  }
  if (cancelled && cancelled()) {
    colours.clear();
    return false;
  }
  std::vector<int32_t> colour(n, -1);
  std::vector<int32_t> stamp;
  int32_t ncolours = 0;
  for (int64_t b = 0; b < nblocks; ++b) {
    if (b % kGroup == 0 && cancelled && cancelled()) {
      colours.clear();
      return false;
    }
    const EarlierNeighbours& e = earlier[b];
    const int32_t v0 = int32_t(b * kColourBlock);
    int32_t from = 0;
    for (int32_t i = 0; i < int32_t(e.end.size()); from = e.end[i++]) {
      const int32_t v = v0 + i;
      if (!movable(v)) continue;
      stamp.resize(ncolours + 1, -1);
      for (int32_t k = from; k < e.end[i]; ++k) stamp[colour[e.list[k]]] = v;
      int32_t c = 0;
      while (c < ncolours && stamp[c] == v) ++c;
      colour[v] = c;
      if (c == ncolours) ++ncolours;
    }
    std::vector<int32_t>().swap(earlier[b].list);  // done with: the memory goes back early
  }
  colours.assign(ncolours, {});
  for (size_t v = 0; v < n; ++v)
    if (colour[v] >= 0) colours[colour[v]].push_back(int32_t(v));
  return true;
}

double WorstQualityAt(const GeomContext& ctx, int32_t v, const Vec3& p, bool* valid, int* bad, double reject_below) {
  const auto& pts = ctx.mesh->points;
  double worst = 1e300;
  *valid = true;
  int nbad = 0;
  if (!ctx.surface_only) {
    for (int32_t t : ctx.vt.of(v)) {
      const Tet& tv = ctx.mesh->tets[t];
      const Vec3* q[4];
      for (int k = 0; k < 4; ++k) q[k] = tv[k] == v ? &p : &pts[tv[k]];
      if (CertainOrientation(*q[0], *q[1], *q[2], *q[3]) <= 0) {
        *valid = false;
        return -1;
      }
      const double Q = LiuJoeQ(*q[0], *q[1], *q[2], *q[3]);
      if (Q < reject_below) {
        *valid = false;
        return -1;
      }
      nbad += Q < kBadQuality;
      worst = std::min(worst, Q);
    }
  } else {
    for (int32_t t : ctx.tris_of(v)) {
      const Tri& tv = ctx.iface.triangles[t];
      const Vec3* q[3];
      for (int k = 0; k < 3; ++k) q[k] = tv[k] == v ? &p : &pts[tv[k]];
      const Vec3 nrm = (*q[1] - *q[0]).cross(*q[2] - *q[0]);
      if (!(nrm.dot(ctx.original_tri_normal[t]) > 0)) {
        *valid = false;
        return -1;
      }
      const double Q = TriangleQuality(*q[0], *q[1], *q[2]);
      if (Q < reject_below) {
        *valid = false;
        return -1;
      }
      nbad += Q < kBadQuality;
      worst = std::min(worst, Q);
    }
  }
  if (bad) *bad = nbad;
  return worst == 1e300 ? 1.0 : worst;
}

// The projector on the null space of the volume gradients of the labels around v. A tet's volume
// is affine in one vertex (its gradient -N_i / 6 involves only the face opposite v), so the
// projector does not depend on where v is: one per vertex and move serves every trial.
Eigen::Matrix3d VolumeNeutralProjector(const GeomContext& ctx, int32_t v) {
  const auto& pts = ctx.mesh->points;
  // a_l = sum over tets of label l at v of dV/dx_v = -N_i / 6 (N_i: outward normal of the face
  // opposite v, times twice its area).
  int32_t labels[16];
  Vec3 grads[16];
  int nl = 0;
  double scale = 0;
  for (int32_t t : ctx.vt.of(v)) {
    const Tet& tv = ctx.mesh->tets[t];
    const int i = LocalIndex(tv, v);
    const auto& f = kTetFaces[i];
    const Vec3 g = -(pts[tv[f[1]]] - pts[tv[f[0]]]).cross(pts[tv[f[2]]] - pts[tv[f[0]]]) / 6.0;
    scale += g.norm();
    const int32_t l = ctx.mesh->labels[t];
    int k = 0;
    while (k < nl && labels[k] != l) ++k;
    if (k == nl) {
      if (nl == 16) return Eigen::Matrix3d::Zero();  // pathological: do not move
      labels[nl] = l, grads[nl] = Vec3::Zero(), ++nl;
    }
    grads[k] += g;
  }
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (int k = 0; k < nl; ++k) {
    const double n = grads[k].norm();
    if (n > 1e-9 * scale) M += (grads[k] / n) * (grads[k] / n).transpose();
  }
  Eigen::Matrix3d P = Eigen::Matrix3d::Identity();
  if (M.trace() == 0) return P;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(M);
  const double lmax = es.eigenvalues()[2];
  for (int k = 0; k < 3; ++k)
    if (es.eigenvalues()[k] > 1e-8 * lmax) {
      const Vec3 e = es.eigenvectors().col(k);
      P -= e * e.transpose();
    }
  return P;
}

// Sliding a surface vertex along a curved patch keeps the vertex on it but can make the
// triangles around it cut chords through the original surface (poly52's rounded cube edges):
// the edge midpoints and centroids of its interface triangles, and the points halfway between
// each centroid and v (where a triangle whose corner v slid over a fold is farthest from it, not
// at the midpoints), must stay within 1.5 x the allowed vertex distance of the original patch too. Each edge midpoint is checked once (an
// edge is shared by two triangles of the fan), each walk starts where the previous one ended and
// stops as soon as it is within the limit.
// Curve vertices: each interface triangle at v is judged against the input patch of one of its
// surface vertices (a triangle with none, all on curves and corners, is left alone). A slide along
// a curve keeps the vertex on the curve, but the triangles it pulls along may cut through a curved
// patch: unseen CGAL polycrystal poly_g45s3 measured 0.35 h (meshq) near a triple curve without this.
static bool CurveTrianglesStayClose(GeomContext& ctx, int32_t v, const Vec3& p, double limit2) {
  const auto& pts = ctx.mesh->points;
  for (int32_t t : ctx.tris_of(v)) {
    const Tri& tr = ctx.iface.triangles[t];
    int32_t s = -1;
    for (int32_t u : tr)
      if (u != v && ctx.iface.vertex_class[u] == VertexClass::kSurface && ctx.orig_patch[u] >= 0) s = u;
    if (s < 0) continue;
    const int32_t patch = ctx.orig_patch[s];
    int32_t hint = ctx.hint[s];
    auto far = [&](const Vec3& y) { return !ctx.original.PatchWithin(patch, y, limit2, &hint); };
    Vec3 c = p;
    for (int32_t u : tr) {
      if (u == v) continue;
      c += pts[u];
      if (far(0.5 * (p + pts[u]))) return false;
    }
    if (far(c / 3.0) || far(0.5 * (c / 3.0 + p))) return false;
  }
  return true;
}

bool TrianglesStayClose(GeomContext& ctx, int32_t v, const Vec3& p) {
  const double limit2 = std::pow(1.5 * ctx.max_distance, 2);
  // Both ways: the input must stay near the new triangles (input_coverage.h) as well.
  if (!InputStaysCovered(ctx, v, p, limit2)) return false;
  if (ctx.iface.vertex_class[v] == VertexClass::kCurve) return CurveTrianglesStayClose(ctx, v, p, limit2);
  if (ctx.iface.vertex_class[v] != VertexClass::kSurface) return true;
  const auto& pts = ctx.mesh->points;
  const int32_t patch = ctx.orig_patch[v];
  int32_t hint = ctx.hint[v];
  // The walk stops at the first original triangle within the limit (most points are close).
  auto far = [&](const Vec3& y) { return !ctx.original.PatchWithin(patch, y, limit2, &hint); };
  constexpr int kDone = 64;
  int32_t done[kDone];
  int ndone = 0;
  for (int32_t t : ctx.tris_of(v)) {
    const Tri& tr = ctx.iface.triangles[t];
    Vec3 c = p;
    for (int32_t u : tr) {
      if (u == v) continue;
      c += pts[u];
      bool seen = false;
      for (int j = 0; j < ndone && !seen; ++j) seen = done[j] == u;
      if (seen) continue;
      if (ndone < kDone) done[ndone++] = u;
      if (far(0.5 * (p + pts[u]))) return false;
    }
    if (far(c / 3.0) || far(0.5 * (c / 3.0 + p))) return false;
  }
  return true;
}

bool ConstrainToClass(GeomContext& ctx, int32_t v, const Vec3& p, Constraint c, Vec3* out,
                      const Eigen::Matrix3d* volume_projector) {
  const VertexClass cls = ctx.iface.vertex_class[v];
  const Vec3& x = ctx.mesh->points[v];
  if (cls == VertexClass::kInterior) return *out = p, true;
  if (cls == VertexClass::kFixed) return *out = x, true;
  auto closest = [&](const Vec3& y) {
    return cls == VertexClass::kSurface ? ctx.original.ClosestOnPatch(ctx.orig_patch[v], y, &ctx.hint[v])
                                        : ctx.original.ClosestOnCurve(ctx.orig_curve[v], y, &ctx.hint[v]);
  };
  const Vec3 q = closest(p);
  if (c == Constraint::kProject) return *out = q, true;
  if (c == Constraint::kBound) {
    const Vec3 off = p - q;
    const double d = off.norm();
    *out = d <= ctx.max_distance ? p : Vec3(q + off * (ctx.max_distance / d));
    return true;
  }
  // kProjectKeepVolume
  if (ctx.surface_only) return *out = q, true;
  const Vec3 y = x + (volume_projector ? *volume_projector : VolumeNeutralProjector(ctx, v)) * (q - x);
  // Volume-neutral moves leave the interface by up to half the allowed distance (curves: a quarter:
  // a curve bounds two or more patches, and its neighbouring triangles follow it). q is on the
  // interface, so |y - q| bounds the distance: the walk for y's own closest point is needed only
  // when that bound is above the limit.
  const double limit = (cls == VertexClass::kCurve ? 0.25 : 0.5) * ctx.max_distance;
  if ((y - q).norm() > limit) {
    int32_t hint = ctx.hint[v];
    const Vec3 qy = cls == VertexClass::kSurface ? ctx.original.ClosestOnPatch(ctx.orig_patch[v], y, &hint)
                                                 : ctx.original.ClosestOnCurve(ctx.orig_curve[v], y, &hint);
    if ((y - qy).norm() > limit) return false;
  }
  return *out = y, true;
}

std::map<int32_t, double> LabelVolumeMap(const SegmentedMesh& m) {
  const int64_t n = int64_t(m.tets.size());
  std::map<int32_t, double> v;
  if (n == 0) return v;
  // Each tet's signed volume (SignedVolume) in parallel (the scattered point
  // reads are the dear part); then each label's volumes are summed in tet order by one thread
  // (core/parallel/keyed_sums.h): the same rounding as a serial loop, whatever the thread count.
  // Allocated first: the loop's body cannot throw.
  std::vector<double> tet_volume(n);
  int32_t lo = m.labels[0], hi = m.labels[0];
#pragma omp parallel for schedule(static) reduction(min : lo) reduction(max : hi) if (n > 16384)
  for (int64_t t = 0; t < n; ++t) {
    const Tet& tv = m.tets[t];
    tet_volume[t] = SignedVolume(m.points[tv[0]], m.points[tv[1]], m.points[tv[2]], m.points[tv[3]]);
    lo = std::min(lo, m.labels[t]), hi = std::max(hi, m.labels[t]);
  }
  // Keyed by label - lo (segmentation labels span a small range); a wide range falls back to one
  // map look-up per run of equal labels.
  constexpr int64_t kMaxKeys = int64_t{1} << 20;
  if (int64_t(hi) - int64_t(lo) >= kMaxKeys) {
    double* sum = nullptr;
    int32_t label = 0;
    for (int64_t t = 0; t < n; ++t) {
      if (sum == nullptr || m.labels[t] != label) label = m.labels[t], sum = &v[label];
      *sum += tet_volume[t];
    }
    return v;
  }
  std::vector<char> present;
  const std::vector<double> sum = KeyedSumsInOrder([&](int64_t t) { return m.labels[t] - lo; }, tet_volume.data(),
                                                   n, hi - lo + 1, &present);
  for (int32_t k = 0; k <= hi - lo; ++k)
    if (present[k]) v.emplace(lo + k, sum[k]);
  return v;
}

namespace {

// TryMove's view of the tets around v: their corners, v's slot in each, and the order of their
// quality at v's current position (lowest first: a refused trial is refused at its first tet
// below the floor, which is almost always one of the lowest now). Thread-local, reused.
struct GuardStar {
  std::vector<std::array<Vec3, 4>> p;
  std::vector<uint8_t> slot;
  std::vector<double> q;
  std::vector<int32_t> order;
  double max_cos = -1;  // the largest SmallestDihedralCos of the star (with a dihedral floor)
};

// Fills `s` for v at x and returns WorstQualityAt(ctx, v, x, valid, bad) (the same values).
double GatherGuardStar(const GeomContext& ctx, int32_t v, GuardStar& s, bool* valid, int* bad) {
  const auto& pts = ctx.mesh->points;
  const auto tets = ctx.vt.of(v);
  const int n = int(tets.size());
  s.p.resize(n), s.slot.resize(n), s.q.resize(n), s.order.resize(n);
  *valid = true;
  *bad = 0;
  double worst = 1e300;
  for (int k = 0; k < n; ++k) {
    const Tet& tv = ctx.mesh->tets[tets[k]];
    for (int j = 0; j < 4; ++j) s.p[k][j] = pts[tv[j]];
    s.slot[k] = uint8_t(LocalIndex(tv, v));
    const auto& c = s.p[k];
    if (CertainOrientation(c[0], c[1], c[2], c[3]) <= 0) *valid = false;
    s.q[k] = LiuJoeQ(c[0], c[1], c[2], c[3]);
    *bad += s.q[k] < kBadQuality;
    worst = std::min(worst, s.q[k]);
    int j = k;
    for (; j > 0 && s.q[s.order[j - 1]] > s.q[k]; --j) s.order[j] = s.order[j - 1];
    s.order[j] = k;
  }
  s.max_cos = -1;
  if (!*valid) return *bad = 0, -1;  // as WorstQualityAt, which stops at the inverted tet
  if (ctx.dihedral_floor_cos <= 1)
    for (int k = 0; k < n; ++k) s.max_cos = std::max(s.max_cos, SmallestDihedralCos(s.p[k]));
  return worst == 1e300 ? 1.0 : worst;
}

// WorstQualityAt(ctx, v, p, valid, bad, reject_below) over the gathered star, lowest tets
// first; also stops (invalid) once more than `max_bad` tets are below kBadQuality, or (with
// max_cos <= 1) once a tet's smallest dihedral angle has a cosine above max_cos.
double ScanGuardStar(const GuardStar& s, const Vec3& p, double reject_below, int max_bad,
                     double max_cos, bool* valid, int* bad) {
  *valid = false;
  int nbad = 0;
  double worst = 1e300;
  for (int k : s.order) {
    std::array<Vec3, 4> c = s.p[k];
    c[s.slot[k]] = p;
    if (CertainOrientation(c[0], c[1], c[2], c[3]) <= 0) return -1;
    const double Q = LiuJoeQ(c[0], c[1], c[2], c[3]);
    if (Q < reject_below) return -1;
    nbad += Q < kBadQuality;
    if (nbad > max_bad) return -1;
    worst = std::min(worst, Q);
  }
  if (max_cos <= 1)
    for (int k : s.order) {
      std::array<Vec3, 4> c = s.p[k];
      c[s.slot[k]] = p;
      if (SmallestDihedralCos(c) > max_cos) return -1;
    }
  *valid = true;
  *bad = nbad;
  return worst == 1e300 ? 1.0 : worst;
}

}  // namespace

// Remark 1: shrink the step by 0.618 until nothing inverts (and quality stays acceptable).
double TryMove(GeomContext& ctx, int32_t v, const Vec3& d, Constraint c, Acceptance a, int max_shrinks) {
  if (!ctx.movable(v)) return 0;
  const Vec3 x = ctx.mesh->points[v];
  thread_local GuardStar star;
  bool valid0;
  int bad0 = 0;
  const double old = ctx.surface_only ? WorstQualityAt(ctx, v, x, &valid0, &bad0)
                                      : GatherGuardStar(ctx, v, star, &valid0, &bad0);
  const double required = a == Acceptance::kFloor     ? std::min(old, ctx.q_floor)
                          : a == Acceptance::kRelaxed ? 0.9 * std::min(old, ctx.q_floor)
                                                      : old;
  // kFloor also refuses to push a tet into the lowest quality bin.
  const int max_bad = a == Acceptance::kFloor ? bad0 : std::numeric_limits<int>::max();
  // The dihedral floor: the star's smallest angle may not fall below min(itself, the floor).
  const double max_cos = ctx.dihedral_floor_cos <= 1 && !ctx.surface_only
                             ? std::max(star.max_cos, ctx.dihedral_floor_cos) : 2.0;
  Eigen::Matrix3d vn;
  if (c == Constraint::kProjectKeepVolume && !ctx.surface_only && ctx.iface.vertex_class[v] != VertexClass::kInterior)
    vn = VolumeNeutralProjector(ctx, v);
  double s = 1;
  for (int k = 0; k <= max_shrinks; ++k, s *= 0.618) {
    Vec3 p;
    if (!ConstrainToClass(ctx, v, x + s * d, c, &p, &vn)) continue;
    if (p == x) return 0;
    bool valid;
    int bad = 0;
    // Every acceptance refuses a worst below `required`: the first such element ends the trial.
    const double q = ctx.surface_only ? WorstQualityAt(ctx, v, p, &valid, &bad, required)
                                      : ScanGuardStar(star, p, required, max_bad, max_cos, &valid, &bad);
    if (!valid) continue;
    if (bad > max_bad) continue;
    if (a == Acceptance::kImprove ? q > required : q >= required) {
      // The triangle test is the dearest: done last, for a position that passed the rest.
      if (c == Constraint::kProjectKeepVolume && !TrianglesStayClose(ctx, v, p)) continue;
      // A bounded move keeps v within max_distance of the input, but where the input bends the
      // input's vertex there can end up farther than that from the new triangles (a kink of a
      // curve straightened along its bisector): the converse is asked too.
      if (c == Constraint::kBound && !InputStaysCovered(ctx, v, p, std::pow(1.5 * ctx.max_distance, 2))) continue;
      ctx.mesh->points[v] = p;
      return (p - x).norm();
    }
  }
  return 0;
}

bool ForEachColoured(GeomContext& ctx, const std::function<bool(int32_t)>& want,
                     const std::function<void(int32_t)>& fn) {
  std::vector<int32_t> list;
  for (const auto& colour : ctx.colours) {
    if (ctx.cancelled && ctx.cancelled()) return false;
    list.clear();
    for (int32_t v : colour)
      if (want(v)) list.push_back(v);
    const int64_t n = int64_t(list.size());
    // Dynamic chunks: a vertex's cost varies tenfold (interface vertices walk the original
    // interface, converged ones stop early) and a colour's list is in vertex order, where such
    // vertices cluster. The vertices of a colour share no element: any schedule gives the same
    // result.
    FirstException ex;  // fn allocates: rethrown here (core/parallel/first_exception.h)
#pragma omp parallel for schedule(dynamic, 8) num_threads(ctx.threads) if (n > 32)
    for (int64_t k = 0; k < n; ++k) ex.Run([&] { fn(list[k]); });
    ex.RethrowIfAny();
  }
  return true;
}

std::vector<double> PatchVolumes(const GeomContext& ctx) {
  std::vector<double> vol(ctx.iface.patches.size(), 0.0);
  const auto& p = ctx.mesh->points;
  for (size_t t = 0; t < ctx.iface.triangles.size(); ++t) {
    const Tri& tr = ctx.iface.triangles[t];
    // eq. (11): V = 1/3 \int x.n dA, per triangle det(a, b, c) / 6.
    vol[ctx.iface.triangle_patch[t]] += p[tr[0]].dot(p[tr[1]].cross(p[tr[2]])) / 6.0;
  }
  return vol;
}

Vec3 VertexNormal(const GeomContext& ctx, int32_t v) {
  const auto& p = ctx.mesh->points;
  Vec3 n = Vec3::Zero();
  for (int32_t t : ctx.tris_of(v)) {
    const Tri& tr = ctx.iface.triangles[t];
    n += (p[tr[1]] - p[tr[0]]).cross(p[tr[2]] - p[tr[0]]);
  }
  const double l = n.norm();
  return l > 0 ? Vec3(n / l) : Vec3::Zero();
}

}  // namespace tetflow
