#include "core/geometry/tet_measure.h"

#include <cmath>

#include "core/quality/tet_quality.h"

namespace tetflow {

// Gradient of eq. (1), Q = C V / S^(3/2): grad Q = C (grad V / S^(3/2) - 3/2 V grad S / S^(5/2)),
// grad V = -N_i / 6 with N_i the outward (unnormalized, 2 x area) normal of the face opposite i,
// grad S = 2 sum_j (x_i - x_j).
Vec3 LiuJoeQGradient(const Vec3* p[4], int i) {
  const auto& f = kTetFaces[i];
  const Vec3 N = (*p[f[1]] - *p[f[0]]).cross(*p[f[2]] - *p[f[0]]);
  const Vec3 gV = -N / 6.0;
  Vec3 gS = Vec3::Zero();
  for (int j = 0; j < 4; ++j)
    if (j != i) gS += 2.0 * (*p[i] - *p[j]);
  const double S = SumSquaredEdges(*p[0], *p[1], *p[2], *p[3]);
  const double V = SignedVolume(*p[0], *p[1], *p[2], *p[3]);
  if (!(S > 0)) return Vec3::Zero();
  const double s15 = S * std::sqrt(S);
  return kLiuJoeConstant * (gV / s15 - 1.5 * V * gS / (s15 * S));
}

namespace {

// How DihedralScores scores an angle: warped (kDihedral), the targets' terms (kTargets), or the
// targets' obtuse terms alone (kQCapped).
enum class Scoring { kWarped, kTargets, kCapped };

// The six scored angles s_e of the tet and, for vertex i >= 0, their gradients. Returns false for
// a degenerate tet (a face of zero area).
bool DihedralScores(const Vec3* p[4], int i, double s[6], Vec3 g[6], Scoring scoring) {
  const bool targets = scoring != Scoring::kWarped;
  Vec3 N[4];  // N[k]: outward normal (2 x area) of the face opposite k, for a positive tet
  double N2[4];
  for (int k = 0; k < 4; ++k) {
    const auto& f = kTetFaces[k];
    N[k] = (*p[f[1]] - *p[f[0]]).cross(*p[f[2]] - *p[f[0]]);
    N2[k] = N[k].squaredNorm();
    if (!(N2[k] > 0)) return false;
  }
  double len[4];  // |N_k|
  if (targets)
    for (int k = 0; k < 4; ++k) len[k] = std::sqrt(N2[k]);
  for (int e = 0; e < 6; ++e) {
    const int a = kTetEdges[e][0], b = kTetEdges[e][1];
    int c = -1, d = -1;
    for (int m = 0; m < 4; ++m)
      if (m != a && m != b) (c < 0 ? c : d) = m;
    // Edge (a, b) lies on the faces opposite c and d: theta = pi - angle(N_c, N_d), so
    // |N_c x N_d| = |N_c| |N_d| sin(theta) and -N_c . N_d = |N_c| |N_d| cos(theta).
    const double y = N[c].cross(N[d]).norm(), x = -N[c].dot(N[d]);
    double slope;  // ds/dtheta
    double norm = kRegularDihedralSine;  // (divided by, as the default measure always was)
    if (targets) {  // sin and cos straight from the normals: no trigonometry in the hot measure
      const double r = len[c] * len[d];
      norm = x >= 0 ? kTargetsSinMin : kTargetsSinMax;
      s[e] = y / r / norm, slope = x / r;
      if (scoring == Scoring::kCapped && x >= 0) {  // acute: not scored (never the minimum)
        s[e] = 1e300;
        if (i >= 0) g[e] = Vec3::Zero();
        continue;
      }
    } else if (const double theta = std::atan2(y, x); theta <= M_PI / 2) {
      s[e] = std::sin(theta) / norm, slope = std::cos(theta);
    } else {
      const double phi = M_PI / 2 + (theta - M_PI / 2) * kObtuseWarp;
      s[e] = std::sin(phi) / norm, slope = kObtuseWarp * std::cos(phi);
    }
    if (i < 0) continue;
    // Moving a wing vertex along the outward normal of its face (the face holding the edge and
    // it, i.e. the face opposite the other wing) opens the angle at rate |e| / (2 area):
    // grad_c theta = |e| N_d / |N_d|^2, grad_d theta = |e| N_c / |N_c|^2. The edge's end points
    // take the lever combination that makes the gradients sum to zero (translation) and carry
    // no torque (rotation): grad_a = -(1 - s_c) grad_c - (1 - s_d) grad_d, grad_b = -s_c grad_c
    // - s_d grad_d, s_x = (x - a).e / |e|^2.
    const Vec3 ev = *p[b] - *p[a];
    const double el = ev.norm(), e2 = el * el;
    const Vec3 gc = el * N[d] / N2[d], gd = el * N[c] / N2[c];
    Vec3 gt;
    if (i == c) gt = gc;
    else if (i == d) gt = gd;
    else {
      const double sc = (*p[c] - *p[a]).dot(ev) / e2, sd = (*p[d] - *p[a]).dot(ev) / e2;
      gt = i == a ? Vec3(-(1 - sc) * gc - (1 - sd) * gd) : Vec3(-sc * gc - sd * gd);
    }
    g[e] = slope / norm * gt;
  }
  return true;
}

Scoring ScoringOf(TetMeasure m) {
  if (m == TetMeasure::kTargets) return Scoring::kTargets;
  if (m == TetMeasure::kQCapped) return Scoring::kCapped;
  return Scoring::kWarped;
}

// kQCapped: min(Q / 0.3, min over obtuse theta of sin(theta) / sin(140 deg)).
double QCappedMeasure(const Vec3* p[4], int i, Vec3* grad) {
  if (grad) *grad = Vec3::Zero();
  const double q = LiuJoeQ(*p[0], *p[1], *p[2], *p[3]) / kTargetsQ;
  double s[6];
  Vec3 g[6];
  if (!DihedralScores(p, grad ? i : -1, s, g, Scoring::kCapped)) return 0;
  if (!(SignedVolume(*p[0], *p[1], *p[2], *p[3]) > 0)) return -1;
  int best = 0;
  for (int e = 1; e < 6; ++e)
    if (s[e] < s[best]) best = e;
  if (s[best] < q) {
    if (grad && i >= 0) *grad = g[best];
    return s[best];
  }
  if (grad && i >= 0) *grad = LiuJoeQGradient(p, i) / kTargetsQ;
  return q;
}

}  // namespace

double DihedralMeasure(const Vec3* p[4], int i, Vec3* grad, bool targets) {
  if (grad) *grad = Vec3::Zero();
  double s[6];
  Vec3 g[6];
  if (!DihedralScores(p, grad ? i : -1, s, g, targets ? Scoring::kTargets : Scoring::kWarped)) return 0;
  if (!(SignedVolume(*p[0], *p[1], *p[2], *p[3]) > 0)) return -1;
  int best = 0;
  for (int e = 1; e < 6; ++e)
    if (s[e] < s[best]) best = e;
  if (grad && i >= 0) *grad = g[best];
  return s[best];
}

int MeasureComponents(TetMeasure m, const Vec3* p[4], int i, double limit, Vec3* grads) {
  int n = 0;
  if (m != TetMeasure::kQ) {
    double s[6];
    Vec3 g[6];
    if (!DihedralScores(p, i, s, g, ScoringOf(m))) return 0;
    for (int e = 0; e < 6; ++e)
      if (s[e] <= limit) grads[n++] = g[e];
  }
  const double qs = m == TetMeasure::kTargets || m == TetMeasure::kQCapped ? 1.0 / kTargetsQ : 1.0;
  if (m != TetMeasure::kDihedral && qs * LiuJoeQ(*p[0], *p[1], *p[2], *p[3]) <= limit)
    grads[n++] = qs * LiuJoeQGradient(p, i);
  return n;
}

double MeasureTet(TetMeasure m, const Vec3* p[4], int i, Vec3* grad) {
  if (m == TetMeasure::kDihedral) return DihedralMeasure(p, i, grad);
  const double q = LiuJoeQ(*p[0], *p[1], *p[2], *p[3]);
  if (m == TetMeasure::kQ) {
    if (grad) *grad = LiuJoeQGradient(p, i);
    return q;
  }
  if (m == TetMeasure::kQCapped) return QCappedMeasure(p, i, grad);
  const bool targets = m == TetMeasure::kTargets;
  const double qs = targets ? 1.0 / kTargetsQ : 1.0;
  Vec3 gd;
  const double s = DihedralMeasure(p, i, grad ? &gd : nullptr, targets);
  if (s < qs * q) {
    if (grad) *grad = gd;
    return s;
  }
  if (grad) *grad = qs * LiuJoeQGradient(p, i);
  return qs * q;
}

}  // namespace tetflow
