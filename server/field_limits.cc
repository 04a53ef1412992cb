#include "server/field_limits.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace tetflow::server {

absl::Status CheckLength(const char* field, const std::string& value, size_t limit) {
  if (value.size() <= limit) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(field, ": ", value.size(), " bytes, more than the limit of ", limit));
}

absl::Status CheckSubmitHeader(const v1::SubmitHeader& h, const FieldLimits& l) {
  if (auto s = CheckLength("header.name", h.name(), l.name); !s.ok()) return s;
  if (auto s = CheckLength("header.request_id", h.request_id(), l.request_id); !s.ok()) return s;
  if (auto s = CheckLength("header.file_name", h.file_name(), l.file_name); !s.ok()) return s;
  if (auto s = CheckLength("header.format", h.format(), l.format); !s.ok()) return s;
  if (size_t(h.options_size()) > l.options)
    return absl::InvalidArgumentError(absl::StrCat("header.options: ", h.options_size(),
                                                   " entries, more than the limit of ", l.options));
  for (const auto& [k, v] : h.options()) {
    if (k.size() > l.option_name)
      return absl::InvalidArgumentError(absl::StrCat("header.options: a name of ", k.size(),
                                                     " bytes, more than the limit of ", l.option_name));
    if (v.size() > l.option_value)
      return absl::InvalidArgumentError(absl::StrCat("header.options['", k, "']: a value of ", v.size(),
                                                     " bytes, more than the limit of ", l.option_value));
  }
  return absl::OkStatus();
}

int TrimLabels(v1::QualityStats* stats, int max_labels) {
  auto* m = stats->mutable_per_label();
  if (int(m->size()) <= max_labels) return 0;
  std::vector<std::pair<int64_t, int32_t>> by_size;  // (-tets, label): largest first, then label
  by_size.reserve(m->size());
  for (const auto& [label, ls] : *m) by_size.push_back({-ls.tets(), label});
  std::nth_element(by_size.begin(), by_size.begin() + max_labels, by_size.end());
  const int removed = int(m->size()) - max_labels;
  for (size_t i = size_t(max_labels); i < by_size.size(); ++i) m->erase(by_size[i].second);
  return removed;
}

void TrimLabels(v1::StepEvent* step, int max_labels) {
  auto* d = step->mutable_volume_drift();
  if (int(d->size()) > max_labels) {
    std::vector<std::pair<double, int32_t>> by_drift;  // (-|drift|, label)
    by_drift.reserve(d->size());
    for (const auto& [label, v] : *d) by_drift.push_back({-std::abs(v), label});
    std::nth_element(by_drift.begin(), by_drift.begin() + max_labels, by_drift.end());
    const int removed = int(d->size()) - max_labels;
    for (size_t i = size_t(max_labels); i < by_drift.size(); ++i) d->erase(by_drift[i].second);
    (*step->mutable_counters())["volume_drift_labels_omitted"] = removed;
  }
  if (step->has_stats())
    if (int removed = TrimLabels(step->mutable_stats(), max_labels); removed > 0)
      (*step->mutable_counters())["per_label_omitted"] = removed;
}

}  // namespace tetflow::server
