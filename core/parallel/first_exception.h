// Exceptions out of OpenMP parallel loops. An exception must not leave a parallel region (one
// that does calls std::terminate and ends the process, a server with every job in it), and the
// bodies of the engine's loops allocate, so std::bad_alloc can come from any worker thread.
// The body runs through FirstException::Run, which keeps the first exception thrown (from any
// thread) and skips the remaining bodies; after the loop the caller rethrows it on its own
// thread (RethrowIfAny), where the usual handlers see it, or returns it as a status (ToStatus).
//
//   FirstException ex;
//   #pragma omp parallel for
//   for (int64_t i = 0; i < n; ++i) ex.Run([&] { Work(i); });
//   ex.RethrowIfAny();
#pragma once

#include <atomic>
#include <exception>
#include <new>
#include <stdexcept>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace tetflow {

class FirstException {
 public:
  // Runs body() unless an earlier body threw (the work is abandoned then). Never throws.
  template <typename Body>
  void Run(Body&& body) noexcept {
    if (failed_.load(std::memory_order_relaxed)) return;
    try {
      body();
    } catch (...) {
      bool expected = false;
      // Only the first thread to claim the slot writes it; it is read after the loop's barrier.
      if (claimed_.compare_exchange_strong(expected, true)) first_ = std::current_exception();
      failed_.store(true, std::memory_order_relaxed);
    }
  }

  // After the loop (its implicit barrier): whether a body threw.
  bool failed() const { return first_ != nullptr; }
  void RethrowIfAny() const {
    if (first_) std::rethrow_exception(first_);
  }
  // OK; RESOURCE_EXHAUSTED for std::bad_alloc; INTERNAL with what() for another exception.
  // `where` names the work, e.g. "matching faces".
  absl::Status ToStatus(absl::string_view where) const {
    if (!first_) return absl::OkStatus();
    try {
      std::rethrow_exception(first_);
    } catch (const std::bad_alloc&) {
      return absl::ResourceExhaustedError(absl::StrCat(where, ": ran out of memory (std::bad_alloc)"));
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat(where, ": ", e.what()));
    } catch (...) {
      return absl::InternalError(absl::StrCat(where, ": an exception of unknown type"));
    }
  }

 private:
  std::atomic<bool> failed_{false};
  std::atomic<bool> claimed_{false};
  std::exception_ptr first_;
};

}  // namespace tetflow
