// The example phantom is a valid segmented mesh with the expected labels and volumes.
#include "gtest/gtest.h"
#include "core/mesh/example_meshes.h"
#include "core/mesh/validate.h"
#include "core/quality/stats.h"

namespace tetflow {
namespace {

TEST(VoxelPhantom, ValidWithThreeLabelsAndUnitVolume) {
  for (double jitter : {0.0, 0.15, 1.0}) {
    SegmentedMesh m = MakeVoxelPhantom({.n = 10, .jitter = jitter, .seed = 3});
    ValidateReport r;
    ASSERT_TRUE(ValidateAndOrient(m, {}, nullptr, &r).ok()) << jitter;
    EXPECT_EQ(r.reoriented, 0u);
    const QualityStats s = ComputeStats(m);
    EXPECT_EQ(s.tets, 6 * 1000);
    EXPECT_EQ(s.inverted, 0);
    EXPECT_EQ(s.labels, 3);
    EXPECT_NEAR(s.total_volume, 1.0, 1e-12);  // the cube's faces do not move
    // Patches: (0,1), (0,3), (1,2), (1,3), (2,3): the box touches the ball.
    EXPECT_EQ(s.patches, 5);
    EXPECT_EQ(s.exterior_patches, 2);
    if (jitter == 0.0) {
      // The ball's voxel volume is a multiple of the voxel volume.
      const double v2 = s.per_label.at(2).volume * 1000.0;
      EXPECT_NEAR(v2, std::round(v2), 1e-9);
    } else {
      EXPECT_LT(s.q_min, 0.5);  // jitter made worse tets than the Kuhn tets' 0.657
    }
  }
}

TEST(VoxelPhantom, SameSeedSameMesh) {
  const SegmentedMesh a = MakeVoxelPhantom({.n = 6, .jitter = 0.1, .seed = 7});
  const SegmentedMesh b = MakeVoxelPhantom({.n = 6, .jitter = 0.1, .seed = 7});
  const SegmentedMesh c = MakeVoxelPhantom({.n = 6, .jitter = 0.1, .seed = 8});
  EXPECT_EQ(a.points, b.points);
  EXPECT_NE(a.points, c.points);
}

}  // namespace
}  // namespace tetflow
