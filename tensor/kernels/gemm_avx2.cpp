// AVX2 + FMA fp32 GEMM for one block of C: the fallback for x86 CPUs without AVX-512. Same loop
// nest as gemm_avx512.cpp (read that file's header first), with a smaller register tile:
//
//   kMR x kNR = 6 x 16: 12 accumulators + 2 B vectors + 1 broadcast = 15 of the 16 ymm registers;
//     12 independent chains cover the 8-10 FMAs in flight of 2 pipes x 4-5 cycles latency.
//   kKCMax = 256: a B panel is 256 * 16 * 4 B = 16 KiB, half of a 32 KiB L1D.
//   kMC = 6 * 40 = 240: an A block is 240 * 256 * 4 B = 240 KiB, fits a 256 KiB+ L2 with the B panel.
//   kNC = 4096: as in the AVX-512 kernel.
//
// Packing is plain C++ here (the compiler vectorises the lane-contiguous copies); the fallback is
// kept simple because every machine m23 targets has AVX-512.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "tensor/kernels/gemm_internal.h"
#include "tensor/memory.h"

#pragma GCC push_options
#pragma GCC target("avx2,fma")

namespace m23::kernels::detail {
namespace {

constexpr int64_t kMR = 6;
constexpr int64_t kNR = 16;
constexpr int64_t kKCMax = 256;
constexpr int64_t kMC = kMR * 40;
constexpr int64_t kNC = 4096;

inline int64_t min64(int64_t a, int64_t b) { return a < b ? a : b; }

inline int64_t kc_for(int64_t K) {
  const int64_t blocks = (K + kKCMax - 1) / kKCMax;
  return (K + blocks - 1) / blocks;
}

// Grow-only aligned per-thread buffer (see gemm_avx512.cpp).
class PackBuffer {
 public:
  PackBuffer() = default;
  PackBuffer(const PackBuffer&) = delete;
  PackBuffer& operator=(const PackBuffer&) = delete;
  ~PackBuffer() { release(); }

  float* get(size_t nfloats) {
    if (nfloats > cap_) {
      release();
      cap_ = nfloats > cap_ + cap_ / 2 ? nfloats : cap_ + cap_ / 2;
      data_ = static_cast<float*>(memory::allocate(cap_ * sizeof(float)));
    }
    return data_;
  }

 private:
  void release() {
    if (data_) memory::deallocate(data_, cap_ * sizeof(float));
    data_ = nullptr;
    cap_ = 0;
  }
  float* data_ = nullptr;
  size_t cap_ = 0;
};

thread_local PackBuffer t_apack;
thread_local PackBuffer t_bpack;

// Packs a (kc, R) panel, lane fastest, zero-filling lanes >= valid. Element (k, r) of the source is
// src[k * ls + r * rs]: (ls, rs) = (ld, 1) when lanes are contiguous, (1, ld) when K is.
template <int64_t R>
void pack_panel(const float* src, int64_t ls, int64_t rs, int64_t valid, int64_t kc, float* dst) {
  for (int64_t k = 0; k < kc; ++k) {
    float* d = dst + k * R;
    for (int64_t r = 0; r < valid; ++r) d[r] = src[k * ls + r * rs];
    for (int64_t r = valid; r < R; ++r) d[r] = 0.0f;
  }
}

enum class Store { kOverwrite, kBlend, kAccumulate };

// Mask vector for _mm256_maskstore_ps / maskload_ps: the first n (0..8) lanes on.
inline __m256i lanes8(int64_t n) {
  n = n < 0 ? 0 : (n > 8 ? 8 : n);
  const __m256i idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(n)), idx);
}

inline void store_vec(float* c, __m256i m, __m256 acc, Store mode, __m256 alpha, __m256 beta) {
  if (mode == Store::kOverwrite) {
    _mm256_maskstore_ps(c, m, _mm256_mul_ps(acc, alpha));
  } else if (mode == Store::kBlend) {
    _mm256_maskstore_ps(c, m, _mm256_fmadd_ps(_mm256_maskload_ps(c, m), beta, _mm256_mul_ps(acc, alpha)));
  } else {
    _mm256_maskstore_ps(c, m, _mm256_fmadd_ps(acc, alpha, _mm256_maskload_ps(c, m)));
  }
}

// a: A panel (kc, kMR); b: B panel (kc, kNR), 32-byte aligned; c: (rows, cols) tile of C, stride ldc.
void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b, float* c, int64_t ldc,
                  int64_t rows, int64_t cols, Store mode, float alpha, float beta) {
  __m256 acc0[kMR], acc1[kMR];
#pragma GCC unroll 6
  for (int i = 0; i < kMR; ++i) acc0[i] = acc1[i] = _mm256_setzero_ps();
  for (int64_t k = 0; k < kc; ++k) {
    const __m256 b0 = _mm256_load_ps(b), b1 = _mm256_load_ps(b + 8);
#pragma GCC unroll 6
    for (int i = 0; i < kMR; ++i) {
      const __m256 ai = _mm256_broadcast_ss(a + i);
      acc0[i] = _mm256_fmadd_ps(ai, b0, acc0[i]);
      acc1[i] = _mm256_fmadd_ps(ai, b1, acc1[i]);
    }
    a += kMR;
    b += kNR;
  }
  const __m256 va = _mm256_set1_ps(alpha), vb = _mm256_set1_ps(beta);
  const __m256i m0 = lanes8(cols), m1 = lanes8(cols - 8);
#pragma GCC unroll 6
  for (int i = 0; i < kMR; ++i) {
    if (i < rows) {
      store_vec(c + i * ldc, m0, acc0[i], mode, va, vb);
      store_vec(c + i * ldc + 8, m1, acc1[i], mode, va, vb);
    }
  }
}

}  // namespace

TileShape gemm_avx2_tile() { return {kMR, kNR, kMC}; }

void gemm_avx2_block(const GemmArgs& g, int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
  if (m0 >= m1 || n0 >= n1 || g.K <= 0) return;
  const int64_t kc_max = kc_for(g.K);
  const int64_t mc_max = min64(kMC, (m1 - m0 + kMR - 1) / kMR * kMR);
  float* apack = t_apack.get(static_cast<size_t>(mc_max * kc_max));
  // op(A)(i, k) = A[i * a_rs + k * a_ks]; op(B)(k, j) = B[k * b_ks + j * b_cs].
  const int64_t a_rs = g.trans_a ? 1 : g.lda, a_ks = g.trans_a ? g.lda : 1;
  const int64_t b_ks = g.trans_b ? 1 : g.ldb, b_cs = g.trans_b ? g.ldb : 1;
  for (int64_t jc = n0; jc < n1; jc += kNC) {
    const int64_t nc = min64(kNC, n1 - jc);
    const int64_t npanels = (nc + kNR - 1) / kNR;
    float* bpack = t_bpack.get(static_cast<size_t>(npanels * kNR * kc_max));
    for (int64_t pc = 0; pc < g.K; pc += kc_max) {
      const int64_t kc = min64(kc_max, g.K - pc);
      const Store mode = pc > 0 ? Store::kAccumulate : (g.beta == 0.0f ? Store::kOverwrite : Store::kBlend);
      for (int64_t q = 0; q < npanels; ++q) {
        const int64_t col = jc + q * kNR;
        pack_panel<kNR>(g.B + pc * b_ks + col * b_cs, b_ks, b_cs, min64(kNR, jc + nc - col), kc,
                        bpack + q * kNR * kc);
      }
      for (int64_t ic = m0; ic < m1; ic += kMC) {
        const int64_t mc = min64(kMC, m1 - ic);
        const int64_t mpanels = (mc + kMR - 1) / kMR;
        for (int64_t p = 0; p < mpanels; ++p) {
          const int64_t row = ic + p * kMR;
          pack_panel<kMR>(g.A + row * a_rs + pc * a_ks, a_ks, a_rs, min64(kMR, ic + mc - row), kc,
                          apack + p * kMR * kc);
        }
        for (int64_t q = 0; q < npanels; ++q) {
          const int64_t col = jc + q * kNR, cols = min64(kNR, jc + nc - col);
          for (int64_t p = 0; p < mpanels; ++p) {
            const int64_t row = ic + p * kMR, rows = min64(kMR, ic + mc - row);
            micro_kernel(kc, apack + p * kMR * kc, bpack + q * kNR * kc, g.C + row * g.ldc + col, g.ldc, rows,
                         cols, mode, g.alpha, g.beta);
          }
        }
      }
    }
  }
}

}  // namespace m23::kernels::detail

#pragma GCC pop_options
