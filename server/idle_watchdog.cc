#include "server/idle_watchdog.h"

namespace tetflow::server {

IdleWatchdog::IdleWatchdog() : thread_([this] { Run(); }) {}

IdleWatchdog::~IdleWatchdog() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void IdleWatchdog::Arm(grpc::ServerContext* ctx, absl::Time deadline) {
  std::lock_guard<std::mutex> lock(mu_);
  deadlines_[ctx] = deadline;
  cv_.notify_all();
}

bool IdleWatchdog::Disarm(grpc::ServerContext* ctx) {
  std::lock_guard<std::mutex> lock(mu_);
  deadlines_.erase(ctx);
  return fired_.erase(ctx) > 0;
}

void IdleWatchdog::Run() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    absl::Time next = absl::InfiniteFuture();
    const absl::Time now = absl::Now();
    for (auto it = deadlines_.begin(); it != deadlines_.end();) {
      if (it->second <= now) {
        it->first->TryCancel();
        fired_.insert(it->first);
        it = deadlines_.erase(it);
      } else {
        next = std::min(next, it->second);
        ++it;
      }
    }
    if (next == absl::InfiniteFuture()) cv_.wait(lock);
    else cv_.wait_for(lock, absl::ToChronoNanoseconds(next - now));
  }
}

}  // namespace tetflow::server
