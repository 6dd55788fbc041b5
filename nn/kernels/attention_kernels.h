#pragma once
// Small kernels shared by the fused attention (nn/kernels/attention.cpp) and the view attention
// (nn/kernels/view_attention.cpp); their forward row softmax is the tensor library's
// (kernels::softmax_rows, tensor/kernels/softmax.h). Internal to nn/kernels/. Every loop here either
// runs on one thread or splits work so that each output element is computed by one thread in a fixed
// order: results do not depend on the thread count.
#include <algorithm>
#include <cstdint>
#include <cstring>

#include "tensor/threads.h"

namespace m23::nn::detail {

// Rows of work below which a loop stays on one thread (waking the second costs several us).
inline constexpr int64_t kParallelFloats = 1 << 15;

// y (R, C) rows := bias (C), or 0 if bias is null. Row stride ldy.
inline void fill_rows(float* y, int64_t R, int64_t C, int64_t ldy, const float* bias) {
#pragma omp parallel for schedule(static) if (R * C >= kParallelFloats) num_threads(num_threads())
  for (int64_t r = 0; r < R; ++r) {
    float* yr = y + r * ldy;
    if (bias)
      std::memcpy(yr, bias, static_cast<size_t>(C) * sizeof(float));
    else
      std::memset(yr, 0, static_cast<size_t>(C) * sizeof(float));
  }
}

// out (C) += column sums of a (R, C), row stride lda, rows added in order 0..R-1. One thread.
inline void colsum_acc(const float* a, int64_t R, int64_t C, int64_t lda, float* out) {
  for (int64_t r = 0; r < R; ++r) {
    const float* ar = a + r * lda;
#pragma omp simd
    for (int64_t j = 0; j < C; ++j) out[j] += ar[j];
  }
}

// out (C) = column sums of a (R, C), row stride lda. Threads take disjoint column chunks; each
// column is summed over all rows in order, so the split does not change the result.
inline void colsum(const float* a, int64_t R, int64_t C, int64_t lda, float* out) {
  constexpr int64_t kChunk = 64;
  const int64_t chunks = (C + kChunk - 1) / kChunk;
#pragma omp parallel for schedule(static) if (R * C >= kParallelFloats) num_threads(num_threads())
  for (int64_t c = 0; c < chunks; ++c) {
    const int64_t j0 = c * kChunk, w = std::min(kChunk, C - j0);
    std::fill(out + j0, out + j0 + w, 0.0f);
    colsum_acc(a + j0, R, w, lda, out + j0);
  }
}

// Softmax backward in place: dp (rows, c) := p * (dp - rowsum(p * dp)).
inline void softmax_backward_rows(const float* p, float* dp, int64_t rows, int64_t c) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* pr = p + r * c;
    float* dr = dp + r * c;
    float s = 0.0f;
#pragma omp simd reduction(+ : s)
    for (int64_t j = 0; j < c; ++j) s += pr[j] * dr[j];
#pragma omp simd
    for (int64_t j = 0; j < c; ++j) dr[j] = pr[j] * (dr[j] - s);
  }
}

// a (R, C) block, row stride lda, += bias (C) on every row.
inline void add_bias_block(float* a, int64_t R, int64_t C, int64_t lda, const float* bias) {
  if (!bias) return;
  for (int64_t r = 0; r < R; ++r) {
    float* ar = a + r * lda;
#pragma omp simd
    for (int64_t j = 0; j < C; ++j) ar[j] += bias[j];
  }
}

// a (R, C) block, row stride lda, := 0.
inline void zero_block(float* a, int64_t R, int64_t C, int64_t lda) {
  for (int64_t r = 0; r < R; ++r) std::memset(a + r * lda, 0, static_cast<size_t>(C) * sizeof(float));
}

}  // namespace m23::nn::detail
