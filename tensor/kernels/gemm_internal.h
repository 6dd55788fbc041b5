#pragma once
// Internal to tensor/kernels: the pieces gemm.cpp (dispatch + threads) shares with the ISA kernels.
// gemm.cpp decides who computes which rows/columns of C; a kernel computes them single-threaded.
// Every kernel fixes its K blocking from K alone and sums each C element in the same order
// wherever its block of C starts, so the result does not depend on how C is split.
#include <cstddef>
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
// ragged tile in the middle of C; mc is the largest row chunk worth handing to a thread at once.
struct TileShape {
  int64_t mr = 1, nr = 1, mc = 1;
};

// A blocked x86 kernel (gemm_blocked.h, instantiated by gemm_avx512.cpp and gemm_avx2.cpp). For
// K >= 1 and alpha != 0 (gemm.cpp handles the degenerate cases); each call is single-threaded and
// uses the calling thread's packing buffers.
//
// In parts, so that the threads share one packed B. A BRange is the part of op(B) packed at once:
// K rows [k0, k1) (k0 a multiple of the kernel's K block; k_range() gives the step) and columns
// [n0, n1).
//   k_range: the K range step for products of `ncols` columns;
//   packed_b_floats: size of the packed op(B)[k0:k1, n0:n1], in floats;
//   b_buffer: the calling thread's grow-only buffer of at least that many floats;
//   pack_b: packs share `part` of `parts` of it (threads pack disjoint shares concurrently);
//   rows: adds the K range's part of the product to C[m0:m1, n0:n1] (the range with k0 = 0 applies
//         beta), reading op(B) from bpack. Concurrent calls on disjoint rows are safe.
//   block: all of it, on one thread: C[m0:m1, n0:n1] = alpha * op(A)[m0:m1, :] * op(B)[:, n0:n1]
//          + beta * C.
struct BRange {
  int64_t k0 = 0, k1 = 0, n0 = 0, n1 = 0;
};
struct BlockedKernel {
  TileShape tile;
  int64_t (*k_range)(const GemmArgs& g, int64_t ncols);
  size_t (*packed_b_floats)(const GemmArgs& g, const BRange& r);
  float* (*b_buffer)(size_t floats);
  void (*pack_b)(const GemmArgs& g, const BRange& r, float* bpack, int64_t part, int64_t parts);
  void (*rows)(const GemmArgs& g, const BRange& r, const float* bpack, int64_t m0, int64_t m1);
  void (*block)(const GemmArgs& g, int64_t m0, int64_t m1, int64_t n0, int64_t n1);
};
// AVX-512 (F, BW, DQ, VL) with a 14 x 32 register tile; AVX2 + FMA with 6 x 16. Call only on CPUs
// that have the ISA.
const BlockedKernel& gemm_avx512_kernel();
const BlockedKernel& gemm_avx2_kernel();

// Makes gemm_reference() single-threaded from now on (Eigen's own OpenMP split sizes its blocks by
// the thread count, so its sums would depend on it). gemm.cpp calls it when the reference is the
// kernel gemm() uses; as a benchmark baseline the reference keeps Eigen's threads.
void gemm_reference_single_threaded();

}  // namespace m23::kernels::detail
