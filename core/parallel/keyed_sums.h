// Sums of values grouped by key, each key's values added in index order: the rounding of one
// serial loop, whatever the thread count. The keys are dealt round-robin to the threads; each
// thread scans every key and adds only its own keys' values (into its own array: no cache line
// is shared between threads), so every sum is built by one thread in index order.
#pragma once

#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <vector>

namespace tetflow {

// out[k] = sum over i in increasing order with key_of(i) == k of value[i], for k in [0, nkeys);
// indices whose key is < 0 are skipped. `present`, if given, gets 1 for the keys seen. key_of is
// called from several threads (it must not write). Allocates before its parallel region (which
// cannot throw).
template <typename KeyOf>
std::vector<double> KeyedSumsInOrder(const KeyOf& key_of, const double* value, int64_t n, int32_t nkeys,
                                     std::vector<char>* present = nullptr) {
  std::vector<double> out(std::max<int32_t>(nkeys, 0), 0.0);
  if (present) present->assign(out.size(), 0);
  if (nkeys <= 0 || n <= 0) return out;
  const int threads = int(std::clamp<int64_t>(omp_get_max_threads(), 1, nkeys));
  std::vector<std::vector<double>> sums(threads, std::vector<double>(nkeys, 0.0));
  std::vector<std::vector<char>> seen(threads, std::vector<char>(present ? nkeys : 0, 0));
  int team = 1;  // the team's size as the region ran (it may get fewer threads than asked)
#pragma omp parallel num_threads(threads) if (n > 16384)
  {
    const int k = omp_get_thread_num(), K = omp_get_num_threads();
    if (k == 0) team = K;
    double* sum = sums[k].data();
    char* mark = present ? seen[k].data() : nullptr;
    for (int64_t i = 0; i < n; ++i) {
      const int32_t j = key_of(i);
      if (j < 0 || j % K != k) continue;
      sum[j] += value[i];
      if (mark) mark[j] = 1;
    }
  }
  for (int32_t j = 0; j < nkeys; ++j) {
    out[j] = sums[j % team][j];
    if (present) (*present)[j] = seen[j % team][j];
  }
  return out;
}

}  // namespace tetflow
