#include "core/geometry/untangle.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>

#include "core/interfaces/interface_structure.h"
#include "core/mesh/orientation.h"
#include "core/mesh/validate.h"

namespace tetflow {
namespace {

// eps of the delta rule, in units of sigma of the regular tet with the star's mean edge length
// (sigma = 1 there): small, so that once the star is positive the objective is practically
// the mean ratio, large enough that an inverted tet's gradient is not vanishingly small.
constexpr double kEps = 1e-3;
// A ring of patch neighbours is "flat" when its thickness (smallest principal variance) is below
// this fraction of the middle one: planes of smooth patches; not a sharp boundary edge.
constexpr double kFlatRing = 0.05;
// Up to this, a ring is a curved patch when a quadric fits it (see SetUpConstraint).
constexpr double kCurvedRing = 0.3;
constexpr int kMaxRings = 3;
// An interface vertex farther than this many local edge lengths from the surface fitted through
// its patch neighbours (or from the chord of its curve neighbours) is off its class (pushed);
// a vertex of a smooth patch lies within about a third of that (the fits keep rms < 0.05).
constexpr double kClearlyOff = 0.1;

enum class Role : uint8_t { kInterior, kSurface, kCurve, kCorner };

struct StarTet {
  Vec3 b, c, d;     // the other vertices, ordered so that (p, b, c, d) has the tet's orientation
  double fixed_l2;  // squared lengths of the three edges not at p
};

// sigma = det(S) with S = A W^-1 (W the regular tet with unit edges): sqrt(2) det(b-p, c-p, d-p).
// |S|_F^2 = (sum of the six squared edge lengths) / 2, so eta = sum l^2 / (6 sigma^(2/3)).
struct Objective {
  std::vector<StarTet> star;
  double delta2 = 0;

  static double H(double sigma, double delta2) {
    return 0.5 * (sigma + std::sqrt(sigma * sigma + 4 * delta2));
  }
  // Escobar et al.'s K(p) = sum eta*(p); +inf where h is 0 (delta 0 and a tet not positive).
  double Value(const Vec3& p) const {
    double k = 0;
    for (const StarTet& s : star) {
      const double sigma = std::sqrt(2.0) * (s.b - p).dot((s.c - p).cross(s.d - p));
      const double l2 = s.fixed_l2 + (p - s.b).squaredNorm() + (p - s.c).squaredNorm() +
                        (p - s.d).squaredNorm();
      const double h = H(sigma, delta2);
      if (!(h > 0)) return std::numeric_limits<double>::infinity();
      k += l2 / (6.0 * std::cbrt(h * h));
    }
    return k;
  }
  // dK/dp: d(l2) = 2 sum (p - x_j); d(sigma) = sqrt(2) (d - b) x (c - b); h' = (1 + sigma /
  // sqrt(sigma^2 + 4 delta^2)) / 2.
  Vec3 Gradient(const Vec3& p) const {
    Vec3 g = Vec3::Zero();
    for (const StarTet& s : star) {
      const double sigma = std::sqrt(2.0) * (s.b - p).dot((s.c - p).cross(s.d - p));
      const double l2 = s.fixed_l2 + (p - s.b).squaredNorm() + (p - s.c).squaredNorm() +
                        (p - s.d).squaredNorm();
      const double root = std::sqrt(sigma * sigma + 4 * delta2);
      const double h = 0.5 * (sigma + root);
      if (!(h > 0)) continue;
      const double dh = 0.5 * (1 + (root > 0 ? sigma / root : 1));
      const Vec3 dl2 = 2.0 * (3.0 * p - s.b - s.c - s.d);
      const Vec3 dsigma = std::sqrt(2.0) * (s.d - s.b).cross(s.c - s.b);
      const double h23 = std::cbrt(h * h);
      g += dl2 / (6.0 * h23) - (l2 / 6.0) * (2.0 / 3.0) / (h23 * h) * dh * dsigma;
    }
    return g;
  }
};

class Untangler {
 public:
  Untangler(SegmentedMesh& mesh, const TetNeighbors& nb, const UntangleOptions& options)
      : mesh_(mesh), nb_(nb), options_(options) {}

  absl::StatusOr<UntangleResult> Run(const std::function<void(const UntangleProgress&)>& on_stage);

 private:
  bool BadTet(int32_t t) const {
    const Tet& q = mesh_.tets[t];
    const auto& p = mesh_.points;
    return CertainOrientation(p[q[0]], p[q[1]], p[q[2]], p[q[3]]) <= 0;
  }
  bool Movable(int32_t v, int stage) const {
    switch (role_[v]) {
      case Role::kInterior: return true;
      case Role::kSurface:
      case Role::kCurve: return stage >= 2;
      case Role::kCorner: return stage >= 3;
    }
    return false;
  }
  // Constraint of v's class: returns false when v cannot move in this stage (a surface vertex
  // whose patch ring is not flat). Sets the projector used by Constrain.
  bool SetUpConstraint(int32_t v, int stage);
  bool SetUpClassConstraint(int32_t v, int stage);
  bool SetUpVolumeConstraint(int32_t v);
  Vec3 Constrain(int32_t v, const Vec3& p) const;
  Vec3 ProjectGradient(const Vec3& g) const;
  bool StarPositive(int32_t v, const Vec3& p) const;
  // One visit of v: Escobar's objective minimized by projected gradient descent with Armijo
  // backtracking. Returns true when v moved.
  bool Optimize(int32_t v, int stage, bool smoothing_only);
  std::vector<int32_t> Active(const std::vector<int32_t>& bad, int stage, int rings) const;
  void Rescan(std::vector<int32_t>* bad, const std::vector<int32_t>& touched_vertices) const;
  UntangleProgress Progress(const std::string& stage, int sweeps) const;

  SegmentedMesh& mesh_;
  const TetNeighbors& nb_;
  UntangleOptions options_;
  VertexTets vt_;
  std::vector<Role> role_;
  std::vector<std::vector<int32_t>> patch_ring_;       // surface vertices: patch neighbours
  std::vector<std::array<int32_t, 2>> curve_ends_;     // curve vertices: the two curve neighbours
  std::vector<std::array<int32_t, 2>> curve_far_;      // and the two beyond them (-1: none)
  // Vertices taken for pushed off their class (see Run): the only interface vertices put onto
  // the fit of their class; pending while not yet put back (left out of others' fits).
  std::vector<char> suspect_, pending_;
  std::vector<Vec3> input_;
  std::vector<char> moved_;
  // Current constraint.
  enum class Kind { kFree, kPlane, kQuadric, kSegment, kLine } kind_ = Kind::kFree;
  // plane / quadric: point, unit normal; segment: start, end - start; line: point, unit direction
  Vec3 origin_, axis_;
  Vec3 e1_, e2_;        // quadric: the plane's axes
  std::array<double, 6> quadric_{};  // height z(x, y) in units of scale_
  double scale_ = 1;
  Vec3 offset_ = Vec3::Zero();  // added to the projection (see SetUpConstraint)
  Vec3 Lift(const Vec3& p) const;  // onto the quadric, above p's projection on the plane
  double radius_ = 0;   // max distance from the input position
  // How far (local edge lengths) the fit's own points are off it (surfaces: rms); a curve whose
  // neighbours turn sharply has no fit worth trusting (infinity).
  double fit_error_ = 0;
};

bool Untangler::SetUpConstraint(int32_t v, int stage) {
  offset_ = Vec3::Zero();
  if (!SetUpClassConstraint(v, stage)) return false;
  if (kind_ == Kind::kFree) return true;
  // A vertex taken for pushed (Run) and still clearly off its class (farther than 0.1 local
  // edge lengths from the fitted surface or curve) is put onto the fit. Any other slides where no
  // label's volume changes (SetUpVolumeConstraint): a fit is only as good as the patch is
  // smooth, and on a small label a slide along it would move a large part of its volume.
  const Vec3 x = mesh_.points[v];
  const Vec3 q = Constrain(v, x);
  if (!suspect_[v] || (q - x).norm() <= kClearlyOff * radius_ / options_.max_interface_move)
    return SetUpVolumeConstraint(v);
  return true;
}

// The volume of label L in v's star is linear in v's position x: V_L(x + d) = V_L(x) + g_L . d,
// g_L = sum over L's tets (v, b, c, d) of (d - b) x (c - b) / 6 (the gradient of
// det[b - x, c - x, d - x] / 6). Moves with g_L . d = 0 for every label L of the star keep every
// label's volume exactly: a plane (two labels, or one on the boundary: a patch vertex), a line
// (a curve vertex), or no move (a corner). The constraint is set up again at every visit, so
// the vertex follows the interface.
bool Untangler::SetUpVolumeConstraint(int32_t v) {
  static constexpr int kOthers[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  std::map<int32_t, Vec3> grad;
  for (int32_t t : vt_.of(v)) {
    const Tet& q = mesh_.tets[t];
    const int i = LocalIndex(q, v);
    const Vec3 &b = mesh_.points[q[kOthers[i][0]]], &c = mesh_.points[q[kOthers[i][1]]],
               &d = mesh_.points[q[kOthers[i][2]]];
    auto [it, fresh] = grad.try_emplace(mesh_.labels[t], Vec3::Zero());
    it->second += (d - b).cross(c - b) / 6.0;
  }
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  for (const auto& [label, g] : grad) m += g * g.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(m);
  const auto ev = es.eigenvalues();  // increasing
  if (!(ev(2) > 0)) return false;
  // Rank of the gradients, to 1e-10 of the largest (a rounding-level component is none).
  const int rank = 1 + (ev(1) > 1e-10 * ev(2)) + (ev(0) > 1e-10 * ev(2));
  origin_ = mesh_.points[v];
  offset_ = Vec3::Zero();
  if (rank == 1) {
    kind_ = Kind::kPlane;
    axis_ = es.eigenvectors().col(2).normalized();
    return true;
  }
  if (rank == 2) {
    kind_ = Kind::kLine;
    axis_ = es.eigenvectors().col(0).normalized();
    return true;
  }
  return false;
}

bool Untangler::SetUpClassConstraint(int32_t v, int stage) {
  kind_ = Kind::kFree;
  fit_error_ = 0;
  const Role r = role_[v];
  if (r == Role::kInterior || (r == Role::kCorner && stage >= 3)) return true;
  double ell = 0;
  int n = 0;
  for (int32_t t : vt_.of(v))
    for (int32_t w : mesh_.tets[t])
      if (w != v) ell += (mesh_.points[w] - mesh_.points[v]).norm(), ++n;
  ell = n ? ell / n : 1;
  radius_ = options_.max_interface_move * ell;
  if (r == Role::kCurve) {
    const auto [a, b] = curve_ends_[v];
    const auto [a2, b2] = curve_far_[v];
    const Vec3 &pa = mesh_.points[a], &pb = mesh_.points[b];
    if (a2 >= 0 && b2 >= 0 && !pending_[a2] && !pending_[b2] && a2 != b && b2 != a) {
      // The cubic through the four curve neighbours (chord-length parameters, v halfway between
      // its neighbours), at v: Lagrange interpolation; its tangent there is the line v slides on.
      // The chord between the two neighbours is off a curve of curvature k by k h^2 / 8.
      const Vec3 &qa = mesh_.points[a2], &qb = mesh_.points[b2];
      const double half = 0.5 * (pb - pa).norm();
      const std::array<double, 4> t = {-half - (pa - qa).norm(), -half, half, half + (qb - pb).norm()};
      const std::array<const Vec3*, 4> x = {&qa, &pa, &pb, &qb};
      Vec3 p = Vec3::Zero();
      for (int i = 0; i < 4; ++i) {
        double w = 1;
        for (int j = 0; j < 4; ++j)
          if (j != i) w *= (0 - t[j]) / (t[i] - t[j]);
        p += w * *x[i];
      }
      // A curve that turns by more than 30 degrees at a neighbour (the angle between the chords
      // a2-a and a-b, or a-b and b-b2) bends within a few edges: a vertex off the cubic there
      // need not have moved.
      const double cos30 = std::sqrt(3.0) / 2;
      auto turn_ok = [&](const Vec3& u, const Vec3& w) {
        return u.dot(w) >= cos30 * u.norm() * w.norm();
      };
      if (!turn_ok(pa - qa, pb - pa) || !turn_ok(pb - pa, qb - pb))
        fit_error_ = std::numeric_limits<double>::infinity();
      if (half > 0 && p.allFinite()) {
        origin_ = p;
        axis_ = (pb - pa).normalized();
        kind_ = Kind::kLine;
        return true;
      }
    }
    // Near the curve's ends (or a curve that turns sharply), only the chord: too rough a fit
    // to tell a pushed vertex from a bend.
    fit_error_ = std::numeric_limits<double>::infinity();
    origin_ = pa;
    axis_ = pb - origin_;
    kind_ = Kind::kSegment;
    return axis_.squaredNorm() > 0;
  }
  if (r != Role::kSurface) return false;
  std::vector<int32_t> ring;
  for (int32_t w : patch_ring_[v])
    if (!pending_[w]) ring.push_back(w);
  // A surface vertex on a sharp fold of its patch (a boundary box edge) is held like a corner.
  const bool corner_stage = stage >= 3;
  if (ring.size() < 3) return corner_stage;
  Vec3 c = Vec3::Zero();
  for (int32_t w : ring) c += mesh_.points[w];
  c /= double(ring.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int32_t w : ring) {
    const Vec3 d = mesh_.points[w] - c;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  const auto ev = es.eigenvalues();  // increasing
  if (!(ev(1) > 0) || ev(0) > kCurvedRing * ev(1)) return corner_stage;
  const bool flat = ev(0) <= kFlatRing * ev(1);
  fit_error_ = std::sqrt(ev(0) / double(ring.size())) / ell;  // rms off the ring's plane
  origin_ = c;
  axis_ = es.eigenvectors().col(0).normalized();
  kind_ = Kind::kPlane;
  // On a curved patch the vertex belongs on the surface through its neighbours, not on their
  // plane: the height over that plane fitted by a quadric to the patch's 2-ring (least squares,
  // at least 8 points), kept when it fits them to within 0.05 local edge lengths (rms).
  e1_ = es.eigenvectors().col(2).normalized();
  e2_ = axis_.cross(e1_);
  std::vector<int32_t> pts = ring;
  for (int32_t w : ring)
    for (int32_t x : patch_ring_[w])
      if (!pending_[x]) pts.push_back(x);
  std::sort(pts.begin(), pts.end());
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  pts.erase(std::remove(pts.begin(), pts.end(), v), pts.end());
  if (pts.size() >= 8) {
    Eigen::MatrixXd a(pts.size(), 6);
    Eigen::VectorXd z(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) {
      const Vec3 d = mesh_.points[pts[i]] - c;
      const double x = d.dot(e1_) / ell, y = d.dot(e2_) / ell;
      a.row(i) << x * x, x * y, y * y, x, y, 1;
      z(i) = d.dot(axis_) / ell;
    }
    const Eigen::VectorXd coef = a.colPivHouseholderQr().solve(z);
    const double rms = std::sqrt((a * coef - z).squaredNorm() / double(pts.size()));
    if (coef.allFinite() && rms < 0.05) {
      fit_error_ = rms;
      for (int i = 0; i < 6; ++i) quadric_[i] = coef(i);
      scale_ = ell;
      kind_ = Kind::kQuadric;
    }
  }
  // A curved ring that no quadric fits (a sharp fold) holds the vertex like a corner.
  if (!flat && kind_ != Kind::kQuadric) {
    kind_ = Kind::kFree;
    return corner_stage;
  }
  return true;
}

Vec3 Untangler::Constrain(int32_t v, const Vec3& p) const {
  Vec3 q = p;
  switch (kind_) {
    case Kind::kFree: return q;
    case Kind::kPlane: q = p - (p - origin_).dot(axis_) * axis_; break;
    case Kind::kQuadric: q = Lift(p); break;
    case Kind::kSegment: {
      const double s = std::clamp((p - origin_).dot(axis_) / axis_.squaredNorm(), 0.05, 0.95);
      q = origin_ + s * axis_;
      break;
    }
    case Kind::kLine: q = origin_ + (p - origin_).dot(axis_) * axis_; break;
  }
  q += offset_;
  const Vec3 d = q - input_[v];
  const double len = d.norm();
  if (len > radius_) {
    q = input_[v] + d * (radius_ / len);
    if (kind_ == Kind::kPlane) q -= (q - origin_).dot(axis_) * axis_ - offset_;
    if (kind_ == Kind::kQuadric) q = Lift(q - offset_) + offset_;
    if (kind_ == Kind::kLine) q = origin_ + (q - origin_).dot(axis_) * axis_;
  }
  return q;
}

Vec3 Untangler::Lift(const Vec3& p) const {
  const Vec3 d = p - origin_;
  const double x = d.dot(e1_) / scale_, y = d.dot(e2_) / scale_;
  const auto& c = quadric_;
  const double z = c[0] * x * x + c[1] * x * y + c[2] * y * y + c[3] * x + c[4] * y + c[5];
  return origin_ + scale_ * (x * e1_ + y * e2_ + z * axis_);
}

Vec3 Untangler::ProjectGradient(const Vec3& g) const {
  switch (kind_) {
    case Kind::kFree: return g;
    case Kind::kPlane:
    case Kind::kQuadric: return g - g.dot(axis_) * axis_;  // then lifted by Constrain
    case Kind::kSegment: {
      const Vec3 u = axis_.normalized();
      return g.dot(u) * u;
    }
    case Kind::kLine: return g.dot(axis_) * axis_;
  }
  return g;
}

bool Untangler::StarPositive(int32_t v, const Vec3& p) const {
  for (int32_t t : vt_.of(v)) {
    const Tet& q = mesh_.tets[t];
    std::array<Vec3, 4> x;
    for (int i = 0; i < 4; ++i) x[i] = q[i] == v ? p : mesh_.points[q[i]];
    if (CertainOrientation(x[0], x[1], x[2], x[3]) <= 0) return false;
  }
  return true;
}

bool Untangler::Optimize(int32_t v, int stage, bool smoothing_only) {
  if (!Movable(v, stage) || !SetUpConstraint(v, stage)) return false;
  Objective obj;
  const Vec3 x = mesh_.points[v];
  double sum_edges = 0, sigma_min = std::numeric_limits<double>::infinity();
  for (int32_t t : vt_.of(v)) {
    const Tet& q = mesh_.tets[t];
    const int i = LocalIndex(q, v);
    // Others in an even permutation with v first (see kTetFaces: the orientation is kept).
    static constexpr int kOthers[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    StarTet s{mesh_.points[q[kOthers[i][0]]], mesh_.points[q[kOthers[i][1]]],
              mesh_.points[q[kOthers[i][2]]], 0};
    s.fixed_l2 = (s.b - s.c).squaredNorm() + (s.c - s.d).squaredNorm() + (s.d - s.b).squaredNorm();
    sum_edges += (s.b - x).norm() + (s.c - x).norm() + (s.d - x).norm();
    sigma_min = std::min(sigma_min, std::sqrt(2.0) * (s.b - x).dot((s.c - x).cross(s.d - x)));
    obj.star.push_back(s);
  }
  if (obj.star.empty()) return false;
  const double ell = sum_edges / (3.0 * double(obj.star.size()));
  const double eps = kEps * ell * ell * ell;
  // Escobar et al. eq. (9).
  obj.delta2 = sigma_min < eps ? eps * (eps - sigma_min) : 0.0;
  const bool keep_positive = StarPositive(v, x);
  if (smoothing_only && !keep_positive) return false;
  Vec3 p = Constrain(v, x);
  double kp = obj.Value(p);
  // An interface vertex is on its class's surface or curve: its start is the projection, and
  // the result is measured against it (as against x for a free vertex).
  const double k0 = kind_ == Kind::kFree ? obj.Value(x) : kp * (1 + 1e-12);
  for (int it = 0; it < 40; ++it) {
    const Vec3 g = ProjectGradient(obj.Gradient(p));
    const double gn = g.norm();
    if (!(gn > 0) || !std::isfinite(gn)) break;
    double alpha = 0.3 * ell / gn;
    bool stepped = false;
    for (int k = 0; k < 20; ++k, alpha *= 0.5) {
      const Vec3 q = Constrain(v, p - alpha * g);
      const double kq = obj.Value(q);
      if (kq < kp - 1e-4 * alpha * gn * gn && (!keep_positive || StarPositive(v, q))) {
        p = q;
        kp = kq;
        stepped = true;
        break;
      }
    }
    if (!stepped) break;
  }
  if (!(kp < k0) || (keep_positive && !StarPositive(v, p)) || p == x) return false;
  mesh_.points[v] = p;
  // 2: an interface vertex moved freely (a corner, or held on a sharp fold of its patch).
  moved_[v] = kind_ == Kind::kFree && role_[v] != Role::kInterior ? 2 : std::max<char>(moved_[v], 1);
  return true;
}

std::vector<int32_t> Untangler::Active(const std::vector<int32_t>& bad, int stage, int rings) const {
  std::vector<char> in(mesh_.points.size(), 0);
  std::vector<int32_t> frontier;
  for (int32_t t : bad)
    for (int32_t w : mesh_.tets[t])
      if (!in[w]) in[w] = 1, frontier.push_back(w);
  std::vector<int32_t> all = frontier;
  for (int r = 0; r < rings; ++r) {
    std::vector<int32_t> next;
    for (int32_t v : frontier)
      for (int32_t t : vt_.of(v))
        for (int32_t w : mesh_.tets[t])
          if (!in[w]) in[w] = 1, next.push_back(w);
    all.insert(all.end(), next.begin(), next.end());
    frontier = std::move(next);
  }
  std::vector<int32_t> out;
  for (int32_t v : all)
    if (Movable(v, stage)) out.push_back(v);
  std::sort(out.begin(), out.end());
  return out;
}

void Untangler::Rescan(std::vector<int32_t>* bad, const std::vector<int32_t>& touched) const {
  std::vector<int32_t> cand = *bad;
  for (int32_t v : touched)
    for (int32_t t : vt_.of(v)) cand.push_back(t);
  std::sort(cand.begin(), cand.end());
  cand.erase(std::unique(cand.begin(), cand.end()), cand.end());
  bad->clear();
  for (int32_t t : cand)
    if (BadTet(t)) bad->push_back(t);
}

UntangleProgress Untangler::Progress(const std::string& stage, int sweeps) const {
  UntangleProgress p;
  p.stage = stage;
  p.sweeps = sweeps;
  const TangleReport tr = FindTangle(mesh_, nb_, 0);
  p.inverted = tr.inverted;
  p.degenerate = tr.degenerate;
  p.folded_faces = tr.folded_faces;
  for (size_t v = 0; v < moved_.size(); ++v) {
    if (!moved_[v]) continue;
    if (moved_[v] == 2) {
      ++p.moved_corners;
    } else switch (role_[v]) {
      case Role::kInterior: ++p.moved_interior; break;
      case Role::kSurface: ++p.moved_surface; break;
      case Role::kCurve: ++p.moved_curve; break;
      case Role::kCorner: ++p.moved_corners; break;
    }
    p.max_displacement = std::max(p.max_displacement, (mesh_.points[v] - input_[v]).norm());
  }
  return p;
}

absl::StatusOr<UntangleResult> Untangler::Run(
    const std::function<void(const UntangleProgress&)>& on_stage) {
  const size_t nv = mesh_.points.size();
  vt_ = BuildVertexTets(mesh_);
  // Classes from the labels alone (no feature angle): the folds of a tangle would make every
  // vertex around them a feature curve or corner.
  // Classes: away from the tangle as the pipeline sees them (feature curves at the feature
  // angle: a box edge is a curve, not a patch to cut across); at the vertices of the tangled tets
  // from the labels alone (no feature angle), since the folds there would make every vertex a
  // feature curve or corner.
  std::vector<char> tangled(nv, 0);
  for (int32_t t = 0; t < int32_t(mesh_.tets.size()); ++t)
    if (BadTet(t))
      for (int32_t w : mesh_.tets[t]) tangled[w] = 1;
  auto sharp = BuildInterfaceStructure(mesh_, nb_, options_.feature_angle, options_.cancelled);
  if (!sharp.ok()) return sharp.status();
  auto labels_only = BuildInterfaceStructure(mesh_, nb_, 180.0, options_.cancelled);
  if (!labels_only.ok()) return labels_only.status();
  role_.assign(nv, Role::kInterior);
  patch_ring_.assign(nv, {});
  curve_ends_.assign(nv, {-1, -1});
  curve_far_.assign(nv, {-1, -1});
  suspect_.assign(nv, 0);
  pending_.assign(nv, 0);
  auto take = [&](const InterfaceStructure& iface, bool at_tangle) {
    auto mine = [&](int32_t v) { return bool(tangled[v]) == at_tangle; };
    for (size_t v = 0; v < nv; ++v) {
      if (!mine(int32_t(v))) continue;
      switch (iface.vertex_class[v]) {
        case VertexClass::kInterior: role_[v] = Role::kInterior; break;
        case VertexClass::kSurface: role_[v] = Role::kSurface; break;
        case VertexClass::kCurve: role_[v] = Role::kCurve; break;
        case VertexClass::kFixed: role_[v] = Role::kCorner; break;
      }
      if (vt_.of(int32_t(v)).empty()) role_[v] = Role::kCorner;  // unused vertex: never moved
    }
    for (size_t t = 0; t < iface.triangles.size(); ++t) {
      const Tri& tri = iface.triangles[t];
      for (int k = 0; k < 3; ++k) {
        const int32_t v = tri[k];
        if (!mine(v) || role_[v] != Role::kSurface || iface.vertex_patch[v] != iface.triangle_patch[t])
          continue;
        for (int j = 1; j < 3; ++j) patch_ring_[v].push_back(tri[(k + j) % 3]);
      }
    }
    for (const auto& c : iface.curves) {
      const int n = int(c.vertices.size());
      for (int i = 0; i < n; ++i) {
        const int32_t v = c.vertices[i];
        if (!mine(v) || role_[v] != Role::kCurve) continue;
        if (!c.closed && (i == 0 || i + 1 == n)) {
          role_[v] = Role::kCorner;
          continue;
        }
        curve_ends_[v] = {c.vertices[(i + n - 1) % n], c.vertices[(i + 1) % n]};
        if (c.closed ? n >= 5 : (i >= 2 && i + 2 < n))
          curve_far_[v] = {c.vertices[(i + n - 2) % n], c.vertices[(i + 2) % n]};
      }
    }
  };
  take(*sharp, false);
  take(*labels_only, true);
  for (auto& r : patch_ring_) {
    std::sort(r.begin(), r.end());
    r.erase(std::unique(r.begin(), r.end()), r.end());
  }
  input_ = mesh_.points;
  moved_.assign(nv, 0);

  UntangleResult result;
  std::vector<int32_t> bad;
  for (int32_t t = 0; t < int32_t(mesh_.tets.size()); ++t)
    if (BadTet(t)) bad.push_back(t);
  result.stages.push_back(Progress("start", 0));
  if (on_stage) on_stage(result.stages.back());
  // First, interface vertices of inverted tets that left their class (a surface vertex pushed
  // off its patch, a curve vertex off its curve) are put back on it: onto the surface fitted
  // through their patch neighbours / the segment between their curve neighbours, where that
  // lowers the number of inverted tets around them (elsewhere the interface stage below works
  // on them; a vertex of a small, strongly curved patch that the fit does not follow is not
  // moved for nothing).
  // Moving interior vertices around a pushed interface vertex instead would untangle too, but
  // leave the spike in the interface and the labels' volumes changed.
  {
    auto local_length = [&](int32_t v) {
      double sum = 0;
      int n = 0;
      for (int32_t t : vt_.of(v))
        for (int32_t w : mesh_.tets[t])
          if (w != v) sum += (mesh_.points[w] - mesh_.points[v]).norm(), ++n;
      return n ? sum / n : 0.0;
    };
    std::vector<int32_t> touched;
    for (int pass = 0; pass < 3 && !bad.empty(); ++pass) {
      // The pushed vertices. A vertex pushed through its star inverts tets around it: each of
      // them has it, and its neighbours are each in only some (they do not share a tet with
      // another pushed vertex). So in each inverted tet the vertex in the most inverted tets
      // (ties: the farthest off the fit of its class, in local edge lengths) is the centre of
      // its fold; an interface vertex there, with a fit to trust, is taken for pushed if no
      // other vertex of the tet is in as many. So is the tet's vertex farthest off its fit, if
      // clearly off (a vertex between two folds can be in more inverted tets). Its neighbours
      // look off too (it is in their fits), and a vertex of a small, strongly curved label can be
      // off a fit through its neighbours without having moved: neither is put onto a fit (their
      // moves keep every label's volume, SetUpConstraint).
      std::map<int32_t, double> off;
      auto offset_of = [&](int32_t w) {  // -1: no fit to trust
        auto [it, fresh] = off.try_emplace(w, -1.0);
        if (fresh && (role_[w] == Role::kSurface || role_[w] == Role::kCurve) &&
            SetUpClassConstraint(w, 2) && kind_ != Kind::kFree && std::isfinite(fit_error_)) {
          offset_ = Vec3::Zero();
          const double ell = local_length(w);
          if (ell > 0) it->second = (Constrain(w, mesh_.points[w]) - mesh_.points[w]).norm() / ell;
        }
        return it->second;
      };
      std::map<int32_t, int> in_bad;
      for (int32_t t : bad)
        for (int32_t w : mesh_.tets[t]) ++in_bad[w];
      for (int32_t t : bad) {
        const Tet& q = mesh_.tets[t];
        int32_t centre = q[0], farthest = -1;
        for (int32_t w : q) {
          if (in_bad[w] > in_bad[centre] || (in_bad[w] == in_bad[centre] && offset_of(w) > offset_of(centre)))
            centre = w;
          if (offset_of(w) >= 0 && (farthest < 0 || offset_of(w) > offset_of(farthest))) farthest = w;
        }
        // The centre, where no other vertex of the tet is in as many inverted tets.
        bool clear_centre = in_bad[centre] >= 2 && offset_of(centre) >= 0;
        for (int32_t w : q)
          if (w != centre && in_bad[w] == in_bad[centre]) clear_centre = false;
        if (clear_centre) suspect_[centre] = pending_[centre] = 1;
        // The one farthest off, if clearly off (also 3 times farther than the fit's own points
        // are from it): a vertex of a neighbour's fold can have more inverted tets.
        if (farthest >= 0) {
          SetUpClassConstraint(farthest, 2);
          const double o = offset_of(farthest);
          if (o > kClearlyOff && o > 3 * fit_error_) suspect_[farthest] = pending_[farthest] = 1;
        }
      }
      // Farthest off first.
      std::vector<std::pair<double, int32_t>> by_offset;
      for (auto [w, o] : off)
        if (pending_[w]) by_offset.push_back({-o, w});
      std::sort(by_offset.begin(), by_offset.end());
      std::vector<int32_t> moved_now;
      for (auto [minus_off, v] : by_offset) {
        // Its fit now without the other pushed vertices not yet back.
        if (!SetUpClassConstraint(v, 2) || kind_ == Kind::kFree) continue;
        offset_ = Vec3::Zero();
        const Vec3 x = mesh_.points[v];
        auto count_bad = [&](const Vec3& at) {
          int n = 0;
          for (int32_t t : vt_.of(v)) {
            const Tet& q = mesh_.tets[t];
            std::array<Vec3, 4> y;
            for (int i = 0; i < 4; ++i) y[i] = q[i] == v ? at : mesh_.points[q[i]];
            n += CertainOrientation(y[0], y[1], y[2], y[3]) <= 0;
          }
          return n;
        };
        // Where it was is not in the data: on its class's fit, halfway between its neighbours
        // (a surface vertex: above its patch ring's centroid; a curve vertex: the cubic through
        // its curve neighbours, or the chord's point nearest to it). Taken as the labels' volume
        // in its star: a surface vertex then slides where that volume is kept (Escobar's
        // objective, SetUpVolumeConstraint), as a push is seldom along the normal and the
        // tangential part left would keep tets inverted. Kept where it lowers the inverted tets
        // around v.
        const char was_moved = moved_[v];
        const int before = count_bad(x);
        mesh_.points[v] = Constrain(v, kind_ == Kind::kSegment ? x : origin_);
        moved_[v] = 1;
        if (role_[v] == Role::kSurface) Optimize(v, 2, false);
        if (count_bad(mesh_.points[v]) >= before) {
          mesh_.points[v] = x;
          moved_[v] = was_moved;
          continue;
        }
        pending_[v] = 0;
        moved_now.push_back(v);
      }
      if (moved_now.empty()) break;
      Rescan(&bad, moved_now);
      touched.insert(touched.end(), moved_now.begin(), moved_now.end());
    }
    std::fill(pending_.begin(), pending_.end(), 0);
    if (!touched.empty()) {
      result.stages.push_back(Progress("interface_projection", 1));
      if (on_stage) on_stage(result.stages.back());
    }
  }
  static const char* kStage[] = {"", "interior", "interface", "corners"};
  for (int stage = 1; stage <= 3 && !bad.empty(); ++stage) {
    int rings = 0, stall = 0, sweeps = 0;
    size_t best = bad.size();
    while (!bad.empty() && sweeps < options_.max_sweeps) {
      if (options_.cancelled && options_.cancelled()) {
        result.cancelled = true;
        return result;
      }
      ++sweeps;
      const std::vector<int32_t> active = Active(bad, stage, rings);
      std::vector<int32_t> touched;
      for (int32_t v : active)
        if (Optimize(v, stage, false)) touched.push_back(v);
      Rescan(&bad, touched);
      if (bad.size() < best) {
        best = bad.size();
        stall = 0;
      } else if (++stall >= 3) {
        stall = 0;
        if (++rings > kMaxRings) break;
      }
    }
    if (sweeps > 0) {
      result.stages.push_back(Progress(kStage[stage], sweeps));
      if (on_stage) on_stage(result.stages.back());
    }
  }
  if (!bad.empty()) {
    result.left_count = int64_t(bad.size());
    for (size_t i = 0; i < bad.size() && i < 8; ++i) result.left.push_back(bad[i]);
    return result;
  }
  // Simultaneous smoothing (same objective, delta 0 once positive): two sweeps over the interior
  // vertices around the moved ones, never making a tet non-positive. Interior only: their moves
  // keep every label's volume exactly; the interfaces are the pipeline's to smooth.
  std::vector<int32_t> region;
  {
    std::vector<char> in(nv, 0);
    for (size_t v = 0; v < nv; ++v)
      if (moved_[v])
        for (int32_t t : vt_.of(int32_t(v)))
          for (int32_t w : mesh_.tets[t]) in[w] = 1;
    for (size_t v = 0; v < nv; ++v)
      if (in[v]) region.push_back(int32_t(v));
  }
  for (int sweep = 0; sweep < 2; ++sweep)
    for (int32_t v : region) Optimize(v, 1, true);
  result.stages.push_back(Progress("smoothing", 2));
  if (on_stage) on_stage(result.stages.back());
  result.untangled = true;
  return result;
}

}  // namespace

absl::StatusOr<UntangleResult> Untangle(SegmentedMesh& mesh, const TetNeighbors& neighbors,
                                        const UntangleOptions& options,
                                        const std::function<void(const UntangleProgress&)>& on_stage) {
  Untangler u(mesh, neighbors, options);
  return u.Run(on_stage);
}

}  // namespace tetflow
