// Cancels calls that have gone quiet: a call registers its context with a deadline, pushes it
// forward on every message, and is cancelled (grpc::ServerContext::TryCancel, which makes a
// blocked Read return false) when the deadline passes. One thread for all calls.
#pragma once

#include <condition_variable>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "absl/time/time.h"
#include <grpcpp/server_context.h>

namespace tetflow::server {

class IdleWatchdog {
 public:
  IdleWatchdog();
  ~IdleWatchdog();
  IdleWatchdog(const IdleWatchdog&) = delete;
  IdleWatchdog& operator=(const IdleWatchdog&) = delete;

  // Arms or re-arms `ctx` to be cancelled at `deadline`.
  void Arm(grpc::ServerContext* ctx, absl::Time deadline);
  // Forgets `ctx`; returns true when it had been cancelled for idleness.
  bool Disarm(grpc::ServerContext* ctx);

 private:
  void Run();
  std::mutex mu_;
  std::condition_variable cv_;
  std::map<grpc::ServerContext*, absl::Time> deadlines_;
  std::set<grpc::ServerContext*> fired_;
  bool stop_ = false;
  std::thread thread_;
};

// Arms on construction, re-arms on Touch(), disarms on destruction.
class IdleGuard {
 public:
  IdleGuard(IdleWatchdog* w, grpc::ServerContext* ctx, absl::Duration idle)
      : w_(idle > absl::ZeroDuration() ? w : nullptr), ctx_(ctx), idle_(idle) {
    Touch();
  }
  ~IdleGuard() { Release(); }
  void Touch() {
    if (w_) w_->Arm(ctx_, absl::Now() + idle_);
  }
  // Disarms; true when the call was cancelled for idleness.
  bool Release() {
    if (!w_) return fired_;
    fired_ = w_->Disarm(ctx_);
    w_ = nullptr;
    return fired_;
  }

 private:
  IdleWatchdog* w_;
  grpc::ServerContext* ctx_;
  absl::Duration idle_;
  bool fired_ = false;
};

}  // namespace tetflow::server
