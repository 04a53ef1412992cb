#include "client/cpp/cli/progress_bar.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

#include "absl/strings/str_format.h"

namespace tetflow::cli {

ProgressBar::ProgressBar(bool enabled) : enabled_(enabled && isatty(fileno(stderr))) {}

std::string ShortDuration(double s) {
  if (s < 0) return "?";
  const long t = long(s + 0.5);
  if (t >= 3600) return absl::StrFormat("%dh%02dm", t / 3600, (t / 60) % 60);
  if (t >= 60) return absl::StrFormat("%dm%02ds", t / 60, t % 60);
  return absl::StrFormat("%ds", t);
}

void ProgressBar::Draw(double fraction, double remaining_seconds, const std::string& text) {
  if (!enabled_) return;
  const int width = 30;
  const double f = std::clamp(fraction, 0.0, 1.0);
  const int filled = int(f * width + 0.5);
  std::fprintf(stderr, "\r[%s%s] %3d%% ETA %-6s %-40.40s", std::string(filled, '#').c_str(),
               std::string(width - filled, '.').c_str(), int(f * 100 + 0.5),
               ShortDuration(remaining_seconds).c_str(), text.c_str());
  std::fflush(stderr);
  drawn_ = true;
}

void ProgressBar::Clear() {
  if (!drawn_) return;
  std::fprintf(stderr, "\r%*s\r", 92, "");
  std::fflush(stderr);
  drawn_ = false;
}

}  // namespace tetflow::cli
