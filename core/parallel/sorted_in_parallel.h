// Sorting a vector on the threads: each thread sorts one contiguous range, then the sorted ranges
// are merged pairwise (in parallel where there are several pairs). Only for element types where
// equal means identical (a strict total order on distinct values, or full-value comparison): the
// result is then the one sorted sequence, the same as std::sort's, whatever the thread count.
#pragma once

#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <vector>


namespace tetflow {

template <typename T>
void SortInParallel(std::vector<T>& v) {
  const int64_t n = int64_t(v.size());
  const int64_t K = n < 65536 ? 1 : std::clamp<int64_t>(omp_get_max_threads(), 1, 16);
  if (K == 1) {
    std::sort(v.begin(), v.end());
    return;
  }
  std::vector<int64_t> cut(K + 1);
  for (int64_t k = 0; k <= K; ++k) cut[k] = n * k / K;
#pragma omp parallel for schedule(static, 1) num_threads(int(K))
  for (int64_t k = 0; k < K; ++k) std::sort(v.begin() + cut[k], v.begin() + cut[k + 1]);
  // Pairwise merges of neighbouring ranges into a buffer and back, until one range is left.
  std::vector<T> buffer(v.size());
  std::vector<T>* from = &v;
  std::vector<T>* to = &buffer;
  for (int64_t width = 1; width < K; width *= 2) {
    const int64_t pairs = (K + 2 * width - 1) / (2 * width);
#pragma omp parallel for schedule(static, 1) num_threads(int(std::min(pairs, K)))
    for (int64_t p = 0; p < pairs; ++p) {
      const int64_t a = cut[2 * p * width], m = cut[std::min(K, 2 * p * width + width)],
                    b = cut[std::min(K, 2 * p * width + 2 * width)];
      std::merge(from->begin() + a, from->begin() + m, from->begin() + m, from->begin() + b, to->begin() + a);
    }
    std::swap(from, to);
  }
  if (from != &v) v.swap(*from);
}

}  // namespace tetflow
