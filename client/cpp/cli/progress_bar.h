// The progress bar of `improve` and `watch` on a terminal: one line on stderr, redrawn in place
// and cleared before any other line is printed, so every step is printed once (on stdout).
// Off when stderr is not a terminal (logs get the step lines only).
#pragma once

#include <string>

namespace tetflow::cli {

class ProgressBar {
 public:
  explicit ProgressBar(bool enabled);  // enabled && isatty(stderr)
  ~ProgressBar() { Clear(); }
  bool enabled() const { return enabled_; }
  // fraction 0..1; remaining_seconds < 0 = unknown.
  void Draw(double fraction, double remaining_seconds, const std::string& text);
  void Clear();  // before printing a line

 private:
  bool enabled_;
  bool drawn_ = false;
};

// "1m05s", "12s", "?"
std::string ShortDuration(double seconds);

}  // namespace tetflow::cli
