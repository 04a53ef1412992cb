// A replacement of the global operator new for tests of allocation failures and sizes: it can
// make one chosen allocation throw std::bad_alloc, and record the largest allocation. It defines
// operator new and delete, so include it in exactly one source file of a test binary.
#pragma once

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

namespace tetflow::alloc_hook {

// When > 0: allocations are counted in `count`, and the one that brings it to fail_at throws.
inline std::atomic<int64_t> fail_at{0};
inline std::atomic<int64_t> count{0};
// When true: the size of the largest allocation is kept in `largest`.
inline std::atomic<bool> track_largest{false};
inline std::atomic<size_t> largest{0};

}  // namespace tetflow::alloc_hook

void* operator new(std::size_t n) {
  namespace h = tetflow::alloc_hook;
  const int64_t at = h::fail_at.load(std::memory_order_relaxed);
  if (at > 0 && h::count.fetch_add(1, std::memory_order_relaxed) + 1 == at) throw std::bad_alloc();
  if (h::track_largest.load(std::memory_order_relaxed)) {
    size_t seen = h::largest.load(std::memory_order_relaxed);
    while (n > seen && !h::largest.compare_exchange_weak(seen, n)) {
    }
  }
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
