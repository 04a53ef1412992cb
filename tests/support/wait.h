// Bounded waits for tests: a wait that can hang fails with a message at its deadline instead of
// running into the ctest timeout, and no test asserts how long something took (speed is measured
// by benchmark commands; a 2-core `ctest -j2` makes any wall-clock bound a flake).
#pragma once

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <memory>
#include <string>
#include <thread>

#include <gtest/gtest.h>

namespace tetflow::testing {

// Generous: only a hang or a lost wake-up reaches it, never a slow but working machine.
inline constexpr std::chrono::seconds kWaitLimit{60};

// Polls `done` every `poll` until it returns true; fails (with `what` and the limit) at the deadline.
template <class Pred>
::testing::AssertionResult WaitFor(Pred done, const std::string& what,
                                   std::chrono::milliseconds limit = kWaitLimit,
                                   std::chrono::milliseconds poll = std::chrono::milliseconds(5)) {
  const auto until = std::chrono::steady_clock::now() + limit;
  for (;;) {
    if (done()) return ::testing::AssertionSuccess();
    if (std::chrono::steady_clock::now() >= until)
      return ::testing::AssertionFailure()
             << "timed out after " << std::chrono::duration<double>(limit).count()
             << " s waiting for: " << what;
    std::this_thread::sleep_for(poll);
  }
}

// Runs a blocking call on its own thread and waits for it with a deadline. A call that never
// returns cannot be abandoned safely (it owns objects of the test), so past the deadline this
// prints `what` and ends the process with a failure instead of hanging to the ctest timeout.
template <class F>
auto FinishesWithin(F fn, const std::string& what, std::chrono::milliseconds limit = kWaitLimit) {
  auto task = std::make_shared<std::packaged_task<decltype(fn())()>>(std::move(fn));
  auto result = task->get_future();
  std::thread t([task] { (*task)(); });
  if (result.wait_for(limit) != std::future_status::ready) {
    std::fprintf(stderr, "FAILED: timed out after %.0f s waiting for: %s\n",
                 std::chrono::duration<double>(limit).count(), what.c_str());
    std::fflush(stderr);
    std::_Exit(1);
  }
  t.join();
  return result.get();
}

}  // namespace tetflow::testing
