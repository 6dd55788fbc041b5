// Reference GEMM through Eigen maps (no copies): the readable baseline the tuned kernel is tested
// against, and the fallback where the tuned kernel cannot run.
//
// GCC 12's AVX-512 intrinsics pass _mm512_undefined_ps() and, inlined into Eigen's kernels with
// -march=native, trip -Wmaybe-uninitialized (GCC PR 105593): silenced for this file only.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"  // the same warning at -O1/-O2 with sanitizers
#include <Eigen/Core>

#include "tensor/kernels/gemm.h"
#include "tensor/kernels/gemm_internal.h"

namespace m23::kernels {
namespace {
using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ColMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
using Stride = Eigen::OuterStride<>;
}  // namespace

void gemm_reference(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                    int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (M == 0 || N == 0) return;
  Eigen::Map<RowMat, 0, Stride> c(C, M, N, Stride(ldc));
  if (beta == 0.0f)
    c.setZero();
  else if (beta != 1.0f)
    c *= beta;
  if (K == 0 || alpha == 0.0f) return;
  // A row-major (M,K) is the same memory as a col-major (K,M): a transposed operand is a ColMat map.
  auto run = [&](const auto& a, const auto& b) { c.noalias() += alpha * (a * b); };
  if (!trans_a && !trans_b)
    run(Eigen::Map<const RowMat, 0, Stride>(A, M, K, Stride(lda)),
        Eigen::Map<const RowMat, 0, Stride>(B, K, N, Stride(ldb)));
  else if (!trans_a && trans_b)
    run(Eigen::Map<const RowMat, 0, Stride>(A, M, K, Stride(lda)),
        Eigen::Map<const ColMat, 0, Stride>(B, K, N, Stride(ldb)));
  else if (trans_a && !trans_b)
    run(Eigen::Map<const ColMat, 0, Stride>(A, M, K, Stride(lda)),
        Eigen::Map<const RowMat, 0, Stride>(B, K, N, Stride(ldb)));
  else
    run(Eigen::Map<const ColMat, 0, Stride>(A, M, K, Stride(lda)),
        Eigen::Map<const ColMat, 0, Stride>(B, K, N, Stride(ldb)));
}

namespace detail {

void gemm_reference_single_threaded() { Eigen::setNbThreads(1); }

}  // namespace detail
}  // namespace m23::kernels
