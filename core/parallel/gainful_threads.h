// Who runs a block of independent work: all threads while that shortens the block, else one.
// On a busy machine a thread put aside by the scheduler holds up a parallel loop's end (its
// barrier), so two threads can take longer than one. A block is run by all threads while its wall
// time is under kMinParallelGain x the threads' own CPU time in the loop (two threads that both
// worked all along: 0.5); after a block that missed it, by one thread, and every kRetryBlocks
// blocks by all again. Only who runs a block changes, never what it computes: the callers'
// results must not depend on the thread count.
//
//   GainfulThreads who(threads);
//   for (each block) {
//     who.BlockStarts();
//     double cpu = 0;
//     #pragma omp parallel num_threads(who.threads()) reduction(+ : cpu)
//     {
//       const double cpu0 = ThreadCpuSeconds();
//       #pragma omp for nowait
//       for (...) Work(i);
//       cpu += ThreadCpuSeconds() - cpu0;  // not the wait at the loop's end
//     }
//     who.BlockEnded(cpu);
//   }
#pragma once

#include <omp.h>
#include <time.h>

#include <algorithm>

namespace tetflow {

// The calling thread's CPU seconds (CLOCK_THREAD_CPUTIME_ID).
inline double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

class GainfulThreads {
 public:
  static constexpr double kMinParallelGain = 0.8;
  static constexpr int kRetryBlocks = 8;

  explicit GainfulThreads(int threads) : all_(std::max(threads, 1)), now_(all_) {}

  // The threads for the next block.
  int threads() const { return now_; }
  // Before the block's parallel loop.
  void BlockStarts() { wall0_ = omp_get_wtime(); }
  // After it, with the threads' CPU seconds in the loop summed.
  void BlockEnded(double cpu_seconds) {
    const double wall = omp_get_wtime() - wall0_;
    if (now_ > 1 && wall > kMinParallelGain * cpu_seconds) {
      now_ = 1;
      alone_ = 0;
    } else if (now_ == 1 && all_ > 1 && ++alone_ >= kRetryBlocks) {
      now_ = all_;
    }
  }

 private:
  int all_, now_;
  int alone_ = 0;
  double wall0_ = 0;
};

}  // namespace tetflow
