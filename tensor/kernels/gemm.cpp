// GEMM dispatch. Until the tuned kernel lands this forwards to the Eigen reference.
#include "tensor/kernels/gemm.h"

namespace m23::kernels {

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  gemm_reference(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

const char* gemm_kernel_name() { return "eigen"; }

}  // namespace m23::kernels
