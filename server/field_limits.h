// Limits on the free text a client sends (names, ids, option names and values): every one of
// them is stored with the job and rewritten with it on each event, so each is bounded.
#pragma once

#include <cstddef>
#include <string>

#include "absl/status/status.h"
#include "tetflow/v1/tetflow.pb.h"

namespace tetflow::server {

struct FieldLimits {
  size_t name = 256;           // SubmitHeader.name
  size_t request_id = 128;
  size_t file_name = 256;
  size_t format = 16;
  size_t options = 64;         // entries
  size_t option_name = 64;
  size_t option_value = 256;
  size_t job_id = 128;         // in requests naming a job
  size_t page_token = 256;
};

// INVALID_ARGUMENT naming the field, its length and the limit.
absl::Status CheckSubmitHeader(const v1::SubmitHeader& h, const FieldLimits& limits = {});
absl::Status CheckLength(const char* field, const std::string& value, size_t limit);

// Step events and statistics carry one map entry per label; a mesh of 10^5 labels would make
// every event that large. At most this many entries are kept per map (the labels of largest
// |volume drift| for the drift map, the largest labels by tet count for per_label); how many
// were left out is in the event's counters ("volume_drift_labels_omitted",
// "per_label_omitted").
inline constexpr int kMaxEventLabels = 256;
void TrimLabels(v1::StepEvent* step, int max_labels = kMaxEventLabels);
// Returns how many entries were removed.
int TrimLabels(v1::QualityStats* stats, int max_labels = kMaxEventLabels);

}  // namespace tetflow::server
