// Each geometric step's defining property on small analytic cases.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/geometry/move_guard.h"
#include "core/geometry/steps.h"
#include "core/geometry/tet_measure.h"
#include "core/topology/flip_measure.h"
#include "core/mesh/orientation.h"
#include "core/quality/tet_quality.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using testing::CubeGrid;

int Id(int n, int i, int j, int k) { return (k * (n + 1) + j) * (n + 1) + i; }

double MinQ(const SegmentedMesh& m) {
  double q = 1;
  for (size_t t = 0; t < m.tets.size(); ++t) q = std::min(q, TetQ(m, t));
  return q;
}

int Inverted(const SegmentedMesh& m) {
  int c = 0;
  for (const Tet& t : m.tets)
    c += CertainOrientation(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]) <= 0;
  return c;
}

double LabelVolume(const SegmentedMesh& m, int label) {
  double v = 0;
  for (size_t t = 0; t < m.tets.size(); ++t)
    if (m.labels[t] == label) v += TetVolume(m, t);
  return v;
}

GeomContext Context(SegmentedMesh& m, double max_distance, double angle = 45) {
  auto c = MakeGeomContext(m, angle, max_distance, 0.0, 2);
  EXPECT_TRUE(c.ok()) << c.status();
  return std::move(*c);
}

TEST(CurveFairing, StraightensANoisyCubeEdgeWithEndsFixed) {
  const int n = 8;
  SegmentedMesh m = CubeGrid(n);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0.02, 0.06);
  // The cube edge y = z = 0: push its inner vertices off the line, alternately in and out (by
  // little enough that the polyline still turns by less than the feature angle: it stays a curve).
  for (int i = 1; i < n; ++i) {
    const double sign = i % 2 ? 1 : -1;
    m.points[Id(n, i, 0, 0)].y() += sign * u(rng);
    m.points[Id(n, i, 0, 0)].z() += sign * u(rng);
  }
  auto deviation = [&] {
    double d = 0;
    for (int i = 1; i < n; ++i) d += m.points[Id(n, i, 0, 0)].tail<2>().norm();
    return d;
  };
  const double before = deviation();
  const Vec3 end0 = m.points[Id(n, 0, 0, 0)], end1 = m.points[Id(n, n, 0, 0)];
  GeomContext ctx = Context(m, 1.0);
  ASSERT_EQ(ctx.iface.vertex_class[Id(n, 3, 0, 0)], VertexClass::kCurve);
  StepOutcome o = CurveFairing(ctx, 40, 0.2);
  EXPECT_GT(o.max_displacement, 0);
  EXPECT_LT(deviation(), 0.5 * before);
  EXPECT_EQ(m.points[Id(n, 0, 0, 0)], end0);
  EXPECT_EQ(m.points[Id(n, n, 0, 0)], end1);
  EXPECT_EQ(Inverted(m), 0);
}

TEST(CurveRegularization, EvensEdgeLengthsAndStaysOnTheCurve) {
  const int n = 8;
  SegmentedMesh m = CubeGrid(n);
  // Slide the inner vertices of the edge y = z = 0 along it: uneven spacing on a straight curve.
  for (int i = 1; i < n; ++i) m.points[Id(n, i, 0, 0)].x() += (i % 2 ? 0.3 : -0.25);
  auto spread = [&] {
    double lo = 1e9, hi = 0;
    for (int i = 0; i < n; ++i) {
      const double l = (m.points[Id(n, i + 1, 0, 0)] - m.points[Id(n, i, 0, 0)]).norm();
      lo = std::min(lo, l), hi = std::max(hi, l);
    }
    return hi - lo;
  };
  const double before = spread();
  GeomContext ctx = Context(m, 0.3);
  CurveRegularization(ctx, 30, 0.4, false);
  EXPECT_LT(spread(), 0.3 * before);
  for (int i = 1; i < n; ++i) EXPECT_NEAR(m.points[Id(n, i, 0, 0)].tail<2>().norm(), 0, 1e-12);
  EXPECT_EQ(Inverted(m), 0);
}

TEST(PatchRegularization, EvensEdgeLengthsAndStaysOnTheFace) {
  const int n = 6;
  SegmentedMesh m = CubeGrid(n);
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-0.25, 0.25);
  for (int j = 1; j < n; ++j)
    for (int i = 1; i < n; ++i) {
      m.points[Id(n, i, j, 0)].x() += u(rng);
      m.points[Id(n, i, j, 0)].y() += u(rng);
    }
  // Spread of the face's axis edge lengths (the Kuhn grid's regular state has them all 1).
  auto spread = [&] {
    double s = 0;
    int c = 0;
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i < n; ++i) {
        s += std::pow((m.points[Id(n, i + 1, j, 0)] - m.points[Id(n, i, j, 0)]).norm() - 1, 2);
        s += std::pow((m.points[Id(n, j, i + 1, 0)] - m.points[Id(n, j, i, 0)]).norm() - 1, 2);
        c += 2;
      }
    return std::sqrt(s / c);
  };
  const double before = spread();
  GeomContext ctx = Context(m, 0.3);
  PatchRegularization(ctx, 30, 0.5, false);
  EXPECT_LT(spread(), 0.6 * before);
  for (int j = 1; j < n; ++j)
    for (int i = 1; i < n; ++i) EXPECT_NEAR(m.points[Id(n, i, j, 0)].z(), 0, 1e-12);
  EXPECT_EQ(Inverted(m), 0);
}

// A ball of label 2 in a cube of label 1: a staircase interface, the "noisy sphere".
int Ball(int i, int j, int k) {
  const double c = 4.5, x = i + 0.5 - c, y = j + 0.5 - c, z = k + 0.5 - c;
  return x * x + y * y + z * z < 2.6 * 2.6 ? 2 : 1;
}

double InterfaceArea(const GeomContext& ctx) {
  double a = 0;
  const auto& p = ctx.mesh->points;
  for (size_t t = 0; t < ctx.iface.triangles.size(); ++t) {
    if (ctx.iface.triangle_labels[t][0] == 0) continue;
    const Tri& tr = ctx.iface.triangles[t];
    a += 0.5 * (p[tr[1]] - p[tr[0]]).cross(p[tr[2]] - p[tr[0]]).norm();
  }
  return a;
}

TEST(PatchFairing, KeepsTheEnclosedVolumeAndReducesRoughness) {
  SegmentedMesh m = CubeGrid(9, Ball);
  const double v0 = LabelVolume(m, 2);
  GeomContext ctx = Context(m, 0.5);
  const double a0 = InterfaceArea(ctx);
  // Roughness: spread of the distance of the interface vertices from the centre.
  auto rough = [&] {
    double s = 0, s2 = 0;
    int c = 0;
    for (size_t t = 0; t < ctx.iface.triangles.size(); ++t) {
      if (ctx.iface.triangle_labels[t][0] == 0) continue;
      for (int32_t v : ctx.iface.triangles[t]) {
        const double r = (m.points[v] - Vec3(4.5, 4.5, 4.5)).norm();
        s += r, s2 += r * r, ++c;
      }
    }
    return std::sqrt(s2 / c - (s / c) * (s / c));
  };
  const double r0 = rough();
  PatchFairing(ctx, 20, 0.1);
  EXPECT_NEAR(LabelVolume(m, 2) / v0, 1.0, 1e-3);
  // Fairing a staircase: its area drops, and the radius spread does not grow.
  EXPECT_LT(InterfaceArea(ctx), 0.97 * a0);
  EXPECT_LT(rough(), 1.05 * r0);
  EXPECT_EQ(Inverted(m), 0);
}

TEST(InteriorSmoothing, NeverLowersTheMinimumQualityAndRaisesIt) {
  for (const std::string objective : {"paper", "worst", "paper+worst", "worst/dihedral", "worst/q+dihedral"}) {
    SegmentedMesh m = CubeGrid(5);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.3, 0.3);
    for (int k = 1; k < 5; ++k)
      for (int j = 1; j < 5; ++j)
        for (int i = 1; i < 5; ++i) m.points[Id(5, i, j, k)] += Vec3(u(rng), u(rng), u(rng));
    ASSERT_EQ(Inverted(m), 0);
    GeomContext ctx = Context(m, 0.3);
    InteriorOptions io;
    io.objective = objective.substr(0, objective.find('/'));
    if (objective.find('/') != std::string::npos) io.measure = objective.substr(objective.find('/') + 1);
    io.iterations = 1;
    // The measure the objective raises (Q unless a dihedral measure is chosen).
    const TetMeasure tm = io.measure == "dihedral" ? TetMeasure::kDihedral
                          : io.measure == "q+dihedral" ? TetMeasure::kQDihedral : TetMeasure::kQ;
    auto min_measure = [&] {
      double q = 1;
      for (const Tet& t : m.tets) {
        const Vec3* p[4] = {&m.points[t[0]], &m.points[t[1]], &m.points[t[2]], &m.points[t[3]]};
        q = std::min(q, MeasureTet(tm, p));
      }
      return q;
    };
    const double q0 = min_measure();
    double prev = q0;
    for (int sweep = 0; sweep < 4; ++sweep) {
      InteriorSmoothing(ctx, io);
      const double q = min_measure();
      EXPECT_GE(q, prev) << objective;
      prev = q;
    }
    EXPECT_GT(prev, q0 + 0.02) << objective;
    EXPECT_EQ(Inverted(m), 0);
  }
}

TEST(TetMeasure, RegularScoresOneAndGradientsMatchFiniteDifferences) {
  const SegmentedMesh r = testing::RegularTet();
  const Tet& rt = r.tets[0];
  const Vec3* reg[4] = {&r.points[rt[0]], &r.points[rt[1]], &r.points[rt[2]], &r.points[rt[3]]};
  for (TetMeasure m : {TetMeasure::kQ, TetMeasure::kDihedral, TetMeasure::kQDihedral})
    EXPECT_NEAR(MeasureTet(m, reg), 1.0, 1e-12);
  // A tet with a 12 degree dihedral angle at edge (0, 1) and acute others scores sin(12)/sin(70.53).
  {
    const double a = 12 * M_PI / 180;
    std::vector<Vec3> p = {Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(1, 0, 0.5), Vec3(std::cos(a), std::sin(a), 0.5)};
    const Vec3* q[4] = {&p[0], &p[1], &p[2], &p[3]};
    if (SignedVolume(p[0], p[1], p[2], p[3]) < 0) std::swap(q[2], q[3]);
    EXPECT_NEAR(DihedralMeasure(q), std::sin(a) / kRegularDihedralSine, 1e-9);
  }
  // Gradients with respect to every vertex of a random positive tet, against central differences.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  int below_cap = 0;  // tets whose targets measure is not the cap
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Vec3> p = {r.points[rt[0]], r.points[rt[1]], r.points[rt[2]], r.points[rt[3]]};
    for (Vec3& x : p) x += Vec3(u(rng), u(rng), u(rng));
    if (SignedVolume(p[0], p[1], p[2], p[3]) <= 0) continue;
    // The targets measure (sines and cosines taken from the face normals) is the flips' one
    // wherever the latter's cap for a tet without an obtuse angle, 1 / sin(140 deg), is not hit.
    {
      const Vec3* q[4] = {&p[0], &p[1], &p[2], &p[3]};
      const double cap = 1 / topology::kSinTargetMax;
      const double t = topology::TargetsMeasure(p[0], p[1], p[2], p[3], LiuJoeQ(p[0], p[1], p[2], p[3]));
      EXPECT_NEAR(std::min(MeasureTet(TetMeasure::kTargets, q), cap), t, 1e-12);
      below_cap += t < cap;
    }
    for (TetMeasure m : {TetMeasure::kQ, TetMeasure::kDihedral, TetMeasure::kTargets, TetMeasure::kQCapped})
      for (int i = 0; i < 4; ++i) {
        const Vec3* q[4] = {&p[0], &p[1], &p[2], &p[3]};
        Vec3 g;
        MeasureTet(m, q, i, &g);
        const double eps = 1e-6;
        for (int d = 0; d < 3; ++d) {
          std::vector<Vec3> a = p, b = p;
          a[i][d] += eps, b[i][d] -= eps;
          const Vec3* qa[4] = {&a[0], &a[1], &a[2], &a[3]};
          const Vec3* qb[4] = {&b[0], &b[1], &b[2], &b[3]};
          EXPECT_NEAR(g[d], (MeasureTet(m, qa) - MeasureTet(m, qb)) / (2 * eps), 1e-5)
              << "measure " << int(m) << " vertex " << i << " axis " << d;
        }
      }
  }
  EXPECT_GE(below_cap, 5);
}

// kQCapped = min(Q / 0.3, sin(theta) / sin(140 deg) over the obtuse angles): a tet opened past
// 140 deg scores below 1 by its obtuse term though its Q is over 0.3; one under 140 deg scores
// Q / 0.3, however small its smallest angle (acute angles are not scored).
TEST(TetMeasure, QCappedIsQOverTargetUnlessAnAngleIsPast140Degrees) {
  // Edge (0, 1) on the z axis; vertex 3 turned by `a` around it from vertex 2: the dihedral angle
  // at that edge is a.
  auto tet = [](double a, double h) {
    const double r = a * M_PI / 180;
    return std::vector<Vec3>{Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(h, 0, 0.5), Vec3(h * std::cos(r), h * std::sin(r), 0.5)};
  };
  auto check = [](std::vector<Vec3> p, bool past_140) {
    if (SignedVolume(p[0], p[1], p[2], p[3]) < 0) std::swap(p[2], p[3]);
    const Vec3* q[4] = {&p[0], &p[1], &p[2], &p[3]};
    const double lq = LiuJoeQ(p[0], p[1], p[2], p[3]);
    const DihedralRange r = DihedralMinMax(p[0], p[1], p[2], p[3]);
    const double m = MeasureTet(TetMeasure::kQCapped, q);
    EXPECT_EQ(r.max > 140 * M_PI / 180, past_140);
    if (past_140) {
      EXPECT_GT(lq, 0.3);  // Q alone would call it a pass
      EXPECT_NEAR(m, std::sin(r.max) / std::sin(140 * M_PI / 180), 1e-12);
      EXPECT_LT(m, 1.0);
    } else {
      EXPECT_LT(lq, 0.3);
      EXPECT_NEAR(m, lq / 0.3, 1e-12);
    }
    return m;
  };
  check(tet(145, 1.2), true);   // a 145 deg wedge of Q 0.366
  check(tet(139, 2.5), false);  // a 139 deg one of Q 0.249
  // A 20 deg wedge of Q 0.262: its smallest angle, which the targets score (sin 20 / sin 25 =
  // 0.81), is not scored.
  std::vector<Vec3> w = tet(20, 0.4);
  if (SignedVolume(w[0], w[1], w[2], w[3]) < 0) std::swap(w[2], w[3]);
  const Vec3* wq[4] = {&w[0], &w[1], &w[2], &w[3]};
  EXPECT_GT(check(w, false), MeasureTet(TetMeasure::kTargets, wq) + 0.05);
}

TEST(MoveGuard, EveryVertexStaysInItsClass) {
  const int n = 6;
  SegmentedMesh m = CubeGrid(n, [](int i, int, int) { return i < 3 ? 1 : 2; });
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  // Jitter interior vertices only; interface vertices start where the classes say.
  GeomContext probe = Context(m, 0.3);
  for (size_t v = 0; v < m.points.size(); ++v)
    if (probe.iface.vertex_class[v] == VertexClass::kInterior) m.points[v] += Vec3(u(rng), u(rng), u(rng));
  const std::vector<Vec3> p0 = m.points;
  const double v1 = LabelVolume(m, 1), v2 = LabelVolume(m, 2);
  GeomContext ctx = Context(m, 0.3);
  InteriorOptions io;
  io.target_quality = 1;
  for (int round = 0; round < 2; ++round) {
    CurveFairing(ctx, 3, 0.1);
    CurveRegularization(ctx, 3, 0.25, true);
    PatchFairing(ctx, 3, 0.1);
    PatchRegularization(ctx, 3, 0.25, true);
    InteriorSmoothing(ctx, io);
  }
  int moved_surface = 0;
  for (size_t v = 0; v < m.points.size(); ++v) {
    const Vec3& x = m.points[v];
    switch (ctx.iface.vertex_class[v]) {
      case VertexClass::kFixed: EXPECT_EQ(x, p0[v]); break;
      case VertexClass::kSurface:
        // The plane x = 3 or a cube face: a flat patch; the vertex stays within the allowed
        // distance (0.3) of its plane.
        if (p0[v].x() == 3) EXPECT_LE(std::abs(x.x() - 3), 0.3 + 1e-12);
        for (int d = 0; d < 3; ++d)
          if (p0[v][d] == 0 || p0[v][d] == n) EXPECT_LE(std::abs(x[d] - p0[v][d]), 0.3 + 1e-12);
        moved_surface += (x - p0[v]).norm() > 1e-6;
        break;
      case VertexClass::kCurve: {
        // Curves here are straight lines along one axis: the other two coordinates stay within
        // the allowed distance.
        int axis = -1;
        for (int d = 0; d < 3; ++d)
          if (p0[v][d] != 0 && p0[v][d] != n && !(d == 0 && p0[v][d] == 3)) axis = d;
        ASSERT_GE(axis, 0) << p0[v].transpose();
        Vec3 off = x - p0[v];
        off[axis] = 0;
        EXPECT_LE(off.norm(), 0.3 + 1e-12) << x.transpose() << " from " << p0[v].transpose();
        break;
      }
      case VertexClass::kInterior: break;
    }
  }
  EXPECT_GT(moved_surface, 0);
  EXPECT_NEAR(LabelVolume(m, 1) / v1, 1, 1e-9);
  EXPECT_NEAR(LabelVolume(m, 2) / v2, 1, 1e-9);
  EXPECT_EQ(Inverted(m), 0);
}

}  // namespace
}  // namespace tetflow
