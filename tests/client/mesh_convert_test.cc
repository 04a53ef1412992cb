// server/mesh_convert on its own, and against the client library's converters (two separate
// implementations of the same wire record): the stored mesh form round-trips exactly and refuses
// every truncation; array chunks of any size reassemble to the mesh; the assembler's size limit;
// statistics and step reports written by the server read back by the client as the engine's
// record, field by field.
#include <gtest/gtest.h>

#include "client/cpp/lib/tetflow_client.h"
#include "core/pipeline/pipeline.h"
#include "core/quality/stats.h"
#include "server/mesh_convert.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

int TwoLabels(int i, int, int) { return i < 2 ? 1 : 7; }

SegmentedMesh MeshWithTriangles() {
  SegmentedMesh m = testing::CubeGrid(6, TwoLabels);  // 343 points, 1296 tets: ~33 KiB of arrays
  m.points[5].x() += 1.0 / 3.0;  // a coordinate with every bit set
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  m.triangle_labels = {1002, 7};
  return m;
}

void ExpectSameMesh(const SegmentedMesh& a, const SegmentedMesh& b, const std::string& what) {
  EXPECT_EQ(a.points, b.points) << what;
  EXPECT_EQ(a.tets, b.tets) << what;
  EXPECT_EQ(a.labels, b.labels) << what;
  EXPECT_EQ(a.triangles, b.triangles) << what;
  EXPECT_EQ(a.triangle_labels, b.triangle_labels) << what;
}

TEST(MeshConvert, StoredFormRoundTripsExactlyAndRefusesEveryTruncation) {
  const SegmentedMesh m = MeshWithTriangles();
  const std::string bytes = server::EncodeMesh(m);
  auto back = server::DecodeMesh(bytes);
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameMesh(*back, m, "decode");
  for (size_t n = 0; n < bytes.size(); n += 7) {
    auto cut = server::DecodeMesh(bytes.substr(0, n));
    EXPECT_FALSE(cut.ok()) << "truncated to " << n << " of " << bytes.size() << " bytes was accepted";
  }
  std::string wrong = bytes;
  wrong[0] = 'X';
  EXPECT_FALSE(server::DecodeMesh(wrong).ok()) << "a wrong magic was accepted";
}

TEST(MeshConvert, ArrayChunksOfAnySizeReassembleToTheMesh) {
  const SegmentedMesh m = MeshWithTriangles();
  for (size_t chunk_bytes : {size_t(1), size_t(12), size_t(100), size_t(1000), size_t(1) << 20}) {
    server::MeshAssembler a(int64_t(1) << 30);
    int chunks = 0;
    ASSERT_TRUE(server::ForEachArrayChunk(m, chunk_bytes, [&](const v1::MeshChunk& c) {
      ++chunks;
      EXPECT_TRUE(a.Add(c).ok());
      return true;
    }));
    v1::SubmitHeader h;
    h.set_encoding(v1::MESH_ENCODING_ARRAYS);
    std::string format;
    auto got = a.Finish(h, &format);
    ASSERT_TRUE(got.ok()) << chunk_bytes << ": " << got.status();
    EXPECT_EQ(format, "arrays");
    ExpectSameMesh(*got, m, "chunks of " + std::to_string(chunk_bytes) + " bytes");
    if (chunk_bytes <= 1000) {  // (chunks are at least 1 KiB)
      EXPECT_GT(chunks, 20) << chunk_bytes;
    }
  }
  // emit returning false stops the walk.
  int seen = 0;
  EXPECT_FALSE(server::ForEachArrayChunk(m, 12, [&](const v1::MeshChunk&) { return ++seen < 3; }));
  EXPECT_EQ(seen, 3);
}

TEST(MeshConvert, TheAssemblerRefusesMoreThanItsLimit) {
  const SegmentedMesh m = testing::CubeGrid(4, TwoLabels);
  server::MeshAssembler a(1000);
  absl::Status last;
  server::ForEachArrayChunk(m, 256, [&](const v1::MeshChunk& c) {
    last = a.Add(c);
    return last.ok();
  });
  EXPECT_TRUE(absl::IsResourceExhausted(last)) << last;
  EXPECT_GT(a.bytes(), 1000);
}

TEST(MeshConvert, ServerStatisticsReadBackByTheClientAreTheEnginesRecord) {
  SegmentedMesh m = testing::CubeGrid(3, TwoLabels);
  m.points[20].y() += 0.2;
  const QualityStats s = ComputeStats(m);
  v1::QualityStats p;
  server::StatsToProto(s, &p);
  const QualityStats r = client::StatsFromProto(p);
  EXPECT_EQ(r.vertices, s.vertices);
  EXPECT_EQ(r.tets, s.tets);
  EXPECT_EQ(r.q_min, s.q_min);
  EXPECT_EQ(r.q_max, s.q_max);
  EXPECT_EQ(r.q_avg, s.q_avg);
  EXPECT_EQ(r.q_bins, s.q_bins);
  EXPECT_EQ(r.dihedral_min, s.dihedral_min);
  EXPECT_EQ(r.dihedral_max, s.dihedral_max);
  EXPECT_EQ(r.min_dihedral_below, s.min_dihedral_below);
  EXPECT_EQ(r.max_dihedral_above_160, s.max_dihedral_above_160);
  EXPECT_EQ(r.max_dihedral_above_170, s.max_dihedral_above_170);
  EXPECT_EQ(r.dihedral_histogram, s.dihedral_histogram);
  EXPECT_EQ(r.inverted, s.inverted);
  EXPECT_EQ(r.edge_length_mean, s.edge_length_mean);
  ASSERT_EQ(r.per_label.size(), s.per_label.size());
  for (const auto& [label, ls] : s.per_label) {
    EXPECT_EQ(r.per_label.at(label).tets, ls.tets) << label;
    EXPECT_EQ(r.per_label.at(label).volume, ls.volume) << label;
  }
  EXPECT_EQ(r.labels, s.labels);
  EXPECT_EQ(r.patches, s.patches);
  EXPECT_EQ(r.exterior_patches, s.exterior_patches);
  EXPECT_EQ(r.interface_triangles, s.interface_triangles);
  EXPECT_EQ(r.interface_area, s.interface_area);
  EXPECT_EQ(r.exterior_area, s.exterior_area);
  EXPECT_EQ(r.total_volume, s.total_volume);
  // Non-trivial values, so that a field dropped on the way would show.
  EXPECT_GT(s.labels, 1);
  EXPECT_GT(s.interface_area, 0);
  EXPECT_FALSE(s.dihedral_histogram.empty());
}

TEST(MeshConvert, ServerStepReportsReadBackByTheClient) {
  StepReport in;
  in.step = "patch_regularization";
  in.iteration = 3;
  in.elapsed_seconds = 1.25;
  in.step_seconds = 0.5;
  in.stats = ComputeStats(testing::CubeGrid(2, TwoLabels));
  in.volume_drift = {{1, 1e-5}, {7, -2e-6}};
  in.max_volume_drift = 1e-5;
  in.max_displacement = 0.125;
  in.counters = {{"moved", 12}, {"flip23", 3}};
  v1::StepEvent e;
  server::StepReportToProto(in, &e);
  const StepReport out = client::StepFromProto(e);
  EXPECT_EQ(out.step, in.step);
  EXPECT_EQ(out.iteration, in.iteration);
  EXPECT_EQ(out.elapsed_seconds, in.elapsed_seconds);
  EXPECT_EQ(out.step_seconds, in.step_seconds);
  EXPECT_EQ(out.volume_drift, in.volume_drift);
  EXPECT_EQ(out.max_volume_drift, in.max_volume_drift);
  EXPECT_EQ(out.max_displacement, in.max_displacement);
  EXPECT_EQ(out.counters, in.counters);
  EXPECT_EQ(out.stats.q_min, in.stats.q_min);
  EXPECT_EQ(out.stats.per_label.size(), in.stats.per_label.size());
}

}  // namespace
}  // namespace tetflow
