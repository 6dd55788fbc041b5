#pragma once
// GEMM: C = alpha * op(A) * op(B) + beta * C, fp32, row-major.
//   op(A) is (M, K): A itself is (M, K) with row stride lda, or, if trans_a, A is (K, M).
//   op(B) is (K, N): B itself is (K, N) with row stride ldb, or, if trans_b, B is (N, K).
//   C is (M, N) with row stride ldc. beta == 0 means C is not read (it may hold NaN).
// Threads: OpenMP over blocks of C; the K loop is never split across threads, so the result is
// bitwise the same for any thread count.
#include <cstdint>

namespace m23::kernels {

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);

// The readable reference (Eigen), used by tests and as the fallback on CPUs without AVX2 + FMA.
void gemm_reference(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                    int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);

// Name of the kernel gemm() dispatches to on this CPU ("avx512", "avx2", "eigen"): cpu_isa()'s, or
// M23_GEMM's.
const char* gemm_kernel_name();

}  // namespace m23::kernels
