// The flip measure (flip_measure.h): min(Liu-Joe Q, dihedral score), where a 12 deg and a
// 160 deg dihedral score the same, checked against the angles computed independently; and
// that ranking by it removes a tet whose Q is fine but whose dihedral angles are not.
#include <cmath>
#include <random>

#include "gtest/gtest.h"
#include "core/quality/tet_quality.h"
#include "core/topology/flip_measure.h"

namespace tetflow::topology {
namespace {

constexpr double kDeg = M_PI / 180;

TEST(FlipMeasure, AngleScoreScale) {
  EXPECT_NEAR(DihedralAngleScore(std::acos(1.0 / 3)), 1.0, 1e-12);  // the regular tet's angle
  EXPECT_NEAR(DihedralAngleScore(12 * kDeg), DihedralAngleScore(160 * kDeg), 1e-12);
  EXPECT_NEAR(DihedralAngleScore(12 * kDeg), 0.2205, 1e-4);
  EXPECT_LT(DihedralAngleScore(171 * kDeg), 0);
  EXPECT_GT(DihedralAngleScore(170 * kDeg), 0);
  // Monotone up to 90 degrees, down after.
  for (int d = 1; d < 180; ++d)
    if (d < 90) EXPECT_LT(DihedralAngleScore(d * kDeg), DihedralAngleScore((d + 1) * kDeg));
    else if (d > 90) EXPECT_GT(DihedralAngleScore(d * kDeg), DihedralAngleScore((d + 1) * kDeg));
}

TEST(FlipMeasure, TetScoreIsTheWorstOfItsSixAngles) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  int checked = 0;
  for (int k = 0; k < 2000; ++k) {
    const Vec3 a(u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng)), c(u(rng), u(rng), u(rng)),
        d(u(rng), u(rng), u(rng));
    if (std::abs(SignedVolume(a, b, c, d)) < 1e-6) continue;
    double want = 2;
    for (double t : DihedralAngles(a, b, c, d)) want = std::min(want, DihedralAngleScore(t));
    ASSERT_NEAR(DihedralScore(a, b, c, d), want, 1e-9) << k;
    // Either orientation gives the same score.
    ASSERT_NEAR(DihedralScore(a, b, d, c), want, 1e-9) << k;
    // With a cap, exactly min(score, cap) (the cap only skips work).
    for (double cap : {0.05, 0.2, 0.5, 1.0})
      ASSERT_NEAR(DihedralScore(a, b, c, d, cap), std::min(want, cap), 1e-9) << k << " " << cap;
    ++checked;
  }
  EXPECT_GT(checked, 1900);
}

TEST(FlipMeasure, SeesAnglesQMisses) {
  // A flat "cap": three vertices of an equilateral triangle and the fourth just above its
  // centre: the measure is at most Q.
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0.5, std::sqrt(3.0) / 2, 0);
  const Vec3 top(0.5, std::sqrt(3.0) / 6, 0.05);
  const double q = LiuJoeQ(a, b, c, top);
  EXPECT_LE(TetFlipMeasure(FlipMeasure::kQDihedral, a, b, c, top), q);
  EXPECT_EQ(TetFlipMeasure(FlipMeasure::kQ, a, b, c, top), q);
  // A tet that passes the Q < 0.2 count (Q 0.217) with a 162 degree dihedral: its measure is
  // that angle's score, below the 160 degree target's 0.2205, so the sweep works on it.
  const Vec3 p0(-0.619, 0.791, 0.637), p1(-0.911, -0.618, 0.9), p2(-0.487, -0.297, -0.363),
      p3(0.175, 0.873, -0.644);
  const double q2 = LiuJoeQ(p0, p1, p2, p3);
  const auto dr = DihedralMinMax(p0, p1, p2, p3);
  ASSERT_GT(q2, 0.21);
  ASSERT_GT(dr.max, 161.9 * kDeg);
  const double measure = TetFlipMeasure(FlipMeasure::kQDihedral, p0, p1, p2, p3);
  EXPECT_NEAR(measure, DihedralAngleScore(dr.max), 1e-9);
  EXPECT_LT(measure, DihedralAngleScore(160 * kDeg));
  EXPECT_LT(measure, q2);
  // The regular tet scores 1 either way.
  const Vec3 r0(1, 1, 1), r1(1, -1, -1), r2(-1, -1, 1), r3(-1, 1, -1);
  ASSERT_GT(SignedVolume(r0, r1, r2, r3), 0);
  EXPECT_NEAR(TetFlipMeasure(FlipMeasure::kQDihedral, r0, r1, r2, r3), 1.0, 1e-12);
}

}  // namespace
}  // namespace tetflow::topology
