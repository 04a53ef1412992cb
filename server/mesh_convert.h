// Between the wire (proto) and the engine's types: meshes (arrays or file bytes), the
// statistics record, step reports; and the compact binary form meshes are stored in.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/mesh/segmented_mesh.h"
#include "core/quality/stats.h"
#include "tetflow/v1/tetflow.pb.h"

namespace tetflow {
struct StepReport;  // core/pipeline/pipeline.h
}  // namespace tetflow

namespace tetflow::server {

// Stored form: "TFM1", counts, then the raw arrays (host byte order). Exact round trip of
// points, tets, labels, triangles and triangle labels.
std::string EncodeMesh(const SegmentedMesh& mesh);
absl::StatusOr<SegmentedMesh> DecodeMesh(absl::string_view bytes);

void StatsToProto(const QualityStats& s, v1::QualityStats* out);
void StepReportToProto(const StepReport& r, v1::StepEvent* out);

// Collects the chunks of a submit and turns them into a checked mesh.
class MeshAssembler {
 public:
  // `max_decoded_bytes`: what a file's compressed or encoded parts may decode to (<= 0: no limit).
  explicit MeshAssembler(int64_t max_bytes, int64_t max_decoded_bytes = 0)
      : max_bytes_(max_bytes), max_decoded_bytes_(max_decoded_bytes) {}
  // RESOURCE_EXHAUSTED once more than max_bytes were received.
  absl::Status Add(const v1::MeshChunk& chunk);
  int64_t bytes() const { return bytes_; }
  // Parses (file) or checks (arrays) and orients the mesh. INVALID_ARGUMENT naming the file or
  // array, the line/index and the problem. *format_name: "arrays" or the file format.
  // `cancelled` (may be empty) is polled by the validation's face matching: CANCELLED then.
  absl::StatusOr<SegmentedMesh> Finish(const v1::SubmitHeader& header, std::string* format_name,
                                       const std::function<bool()>& cancelled = nullptr);

 private:
  int64_t max_bytes_;
  int64_t max_decoded_bytes_;
  int64_t bytes_ = 0;
  std::vector<double> coordinates_;
  std::vector<int32_t> tet_vertices_, tet_labels_, triangle_vertices_, triangle_labels_;
  std::string file_data_;
};

// Emits the mesh as array chunks of about `chunk_bytes` each (coordinates, then tets, labels,
// triangles). Stops early when `emit` returns false; returns false then.
bool ForEachArrayChunk(const SegmentedMesh& mesh, size_t chunk_bytes,
                       const std::function<bool(const v1::MeshChunk&)>& emit);

// Format names the server reads and writes.
const std::vector<std::string>& SupportedFormats();

}  // namespace tetflow::server
