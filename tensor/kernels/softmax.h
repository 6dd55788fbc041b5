#pragma once
// The row softmax of m23: one kernel behind softmax / log_softmax (tensor/ops_nn.cpp) and the fused
// attention kernels of nn/ (nn/kernels/attention.cpp, nn/kernels/view_attention.cpp).
// Each call works on one row on the calling thread, in a fixed order (the max, then one SIMD sum of
// exp(x - max)): callers split rows over threads however they like and get the same bits.
// exp is vmath::vexp (<= 2 ulp, tensor/kernels/vmath.h). The max skips NaN entries: a row with a
// NaN among other entries gives NaN throughout (the sum is NaN); a row of only -inf and NaN gives
// what an all -inf row gives.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "tensor/kernels/vmath.h"

namespace m23::kernels {

namespace detail {

// The largest entry of x (c), c >= 1, that is not NaN; -inf if there is none. std::max(m, v) is
// m < v ? v : m: a NaN v leaves m. (Starting from x[0] rather than from -inf keeps tiny rows, the
// V x V scores of the view attention, fast.)
inline float row_max(const float* x, int64_t c) {
  float m = std::max(-std::numeric_limits<float>::infinity(), x[0]);
#pragma omp simd reduction(max : m)
  for (int64_t j = 1; j < c; ++j) m = std::max(m, x[j]);
  return m;
}

}  // namespace detail

// y (c) := softmax(x (c)), c >= 0; y may be x (in place). A row of all -inf gives 0 rather than NaN.
inline void softmax_row(const float* x, float* y, int64_t c) {
  if (c <= 0) return;
  const float m = detail::row_max(x, c);
  if (m == -std::numeric_limits<float>::infinity()) {
    std::fill(y, y + c, 0.0f);
    return;
  }
  float sum = 0.0f;
#pragma omp simd reduction(+ : sum)
  for (int64_t j = 0; j < c; ++j) {
    const float e = vmath::vexp(x[j] - m);
    y[j] = e;
    sum += e;
  }
  const float inv = 1.0f / sum;
#pragma omp simd
  for (int64_t j = 0; j < c; ++j) y[j] *= inv;
}

// y (c) := log_softmax(x (c)) = x - (max + log(sum exp(x - max))), c >= 0; y may be x. A row of
// all -inf gives -inf.
inline void log_softmax_row(const float* x, float* y, int64_t c) {
  if (c <= 0) return;
  const float m = detail::row_max(x, c);
  if (m == -std::numeric_limits<float>::infinity()) {
    std::fill(y, y + c, m);
    return;
  }
  float sum = 0.0f;
#pragma omp simd reduction(+ : sum)
  for (int64_t j = 0; j < c; ++j) sum += vmath::vexp(x[j] - m);
  const float ls = m + std::log(sum);
#pragma omp simd
  for (int64_t j = 0; j < c; ++j) y[j] = x[j] - ls;
}

// softmax_row of each row of x (rows, c), contiguous rows, into y (may be x). One thread.
inline void softmax_rows(const float* x, float* y, int64_t rows, int64_t c) {
  for (int64_t r = 0; r < rows; ++r) softmax_row(x + r * c, y + r * c, c);
}

}  // namespace m23::kernels
