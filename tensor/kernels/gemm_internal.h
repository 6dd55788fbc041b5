#pragma once
// Internal to tensor/kernels: the pieces gemm.cpp (dispatch + threads) shares with the ISA kernels.
// A tuned kernel computes one rectangular block of C single-threaded; gemm.cpp splits C into such
// blocks, one per thread. Every kernel fixes its K blocking from K alone and sums each C element
// in the same order wherever its block starts, so the result does not depend on the split.
#include <cstdint>

namespace m23::kernels::detail {

// The arguments of gemm() (see gemm.h for the layouts), bundled for the per-thread kernels.
struct GemmArgs {
  bool trans_a = false, trans_b = false;
  int64_t M = 0, N = 0, K = 0;
  float alpha = 1.0f;
  const float* A = nullptr;  // op(A) is (M, K); A is (M, lda) or, if trans_a, (K, lda)
  int64_t lda = 0;
  const float* B = nullptr;  // op(B) is (K, N); B is (K, ldb) or, if trans_b, (N, ldb)
  int64_t ldb = 0;
  float beta = 0.0f;
  float* C = nullptr;  // (M, ldc)
  int64_t ldc = 0;
};

// The register tile of a kernel: gemm.cpp aligns the thread split to it so that no thread gets a
// ragged tile in the middle of C.
struct TileShape {
  int64_t mr = 1, nr = 1;
};

// C[m0:m1, n0:n1] = alpha * op(A)[m0:m1, :] * op(B)[:, n0:n1] + beta * C[m0:m1, n0:n1], for K >= 1
// and alpha != 0 (gemm.cpp handles the degenerate cases). Single-threaded; uses thread-local packing
// buffers, so concurrent calls from different threads are safe.
void gemm_avx512_block(const GemmArgs& g, int64_t m0, int64_t m1, int64_t n0, int64_t n1);
TileShape gemm_avx512_tile();

void gemm_avx2_block(const GemmArgs& g, int64_t m0, int64_t m1, int64_t n0, int64_t n1);
TileShape gemm_avx2_tile();

}  // namespace m23::kernels::detail
