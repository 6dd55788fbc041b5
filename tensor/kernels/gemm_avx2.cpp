// AVX2 + FMA fp32 GEMM: the ISA half of the blocked kernel in gemm_blocked.h (read its header first
// for the loop nest and the packing), for x86 CPUs without AVX-512: the same structure as the
// AVX-512 kernel (packed B shared by the threads, rows handed out in chunks, K blocking fixed by K,
// packing transposed in registers), with 16 ymm registers instead of 32 zmm.
//
// Blocking constants (measured: benchmarks/RESULTS.md, "Tuning record: the AVX2 kernel"):
//   kMR x kNR = 6 x 16: 12 accumulators + 2 B vectors + 1 broadcast A = 15 of the 16 ymm registers;
//     per k: 2 vector loads + 6 broadcasts for 12 FMAs (6 cycles at 2 FMA/cycle), and 12
//     independent chains cover the 8-10 FMAs in flight of 2 pipes x 4-5 cycles latency. (AVX2's FMA
//     takes no broadcast memory operand, so every A value costs a register; 4 x 24 has as many
//     accumulators and needs 7 loads per k for the same 12 FMAs.)
//   kKCMax, kMC: see the constants below.
//
// Everything that executes AVX2 instructions is compiled for it through the target pragma below, so
// this file needs no -march flag; gemm.cpp calls in here only if the CPU has AVX2 and FMA.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "tensor/kernels/gemm_blocked_deps.h"  // before the pragma: see gemm_blocked.h

#pragma GCC push_options
#pragma GCC target("avx2,fma")

#include "tensor/kernels/gemm_blocked.h"

// The K block and the rows of an A block. Overridable only for tuning builds
// (-DM23_GEMM_AVX2_KC=... -DM23_GEMM_AVX2_MC_PANELS=...); the defaults are the measured best.
#ifndef M23_GEMM_AVX2_KC
#define M23_GEMM_AVX2_KC 512
#endif
#ifndef M23_GEMM_AVX2_MC_PANELS
#define M23_GEMM_AVX2_MC_PANELS 20
#endif

namespace m23::kernels::detail {
namespace {

inline int64_t clamp8(int64_t v) { return v < 0 ? 0 : (v > 8 ? 8 : v); }

// Mask vector for _mm256_maskload_ps / _mm256_maskstore_ps: the first n (0..8) lanes on.
inline __m256i lanes8(int64_t n) {
  const __m256i idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(clamp8(n))), idx);
}

// The first n (0..8) floats of src, the rest 0; reads only those n.
inline __m256 load_n(const float* src, int64_t n) {
  if (n >= 8) return _mm256_loadu_ps(src);
  if (n <= 0) return _mm256_setzero_ps();
  return _mm256_maskload_ps(src, lanes8(n));
}

// Writes the first n (1..8) lanes of v to dst and nothing else, without a masked store (slow on
// some AMD cores): 4, 2 and 1 lanes at a time.
inline void store_n(float* dst, __m256 v, int64_t n) {
  if (n >= 8) {
    _mm256_storeu_ps(dst, v);
    return;
  }
  __m128 part = _mm256_castps256_ps128(v);
  if (n >= 4) {
    _mm_storeu_ps(dst, part);
    part = _mm256_extractf128_ps(v, 1);
    dst += 4;
    n -= 4;
  }
  if (n >= 2) {
    _mm_storel_pi(reinterpret_cast<__m64*>(dst), part);
    part = _mm_movehl_ps(part, part);
    dst += 2;
    n -= 2;
  }
  if (n >= 1) _mm_store_ss(dst, part);
}

// In-register transpose: r[i] holds row i of an 8 x 8 tile on entry, column i on exit.
inline void transpose8(__m256 r[8]) {
  __m256 t[8], u[8];
  for (int i = 0; i < 4; ++i) {
    t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  // u[4h + c]: in each 128-bit half, rows 4h..4h+3 of column c (low half) and c + 4 (high half).
  for (int h = 0; h < 2; ++h) {
    u[4 * h + 0] = _mm256_shuffle_ps(t[4 * h], t[4 * h + 2], _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * h + 1] = _mm256_shuffle_ps(t[4 * h], t[4 * h + 2], _MM_SHUFFLE(3, 2, 3, 2));
    u[4 * h + 2] = _mm256_shuffle_ps(t[4 * h + 1], t[4 * h + 3], _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * h + 3] = _mm256_shuffle_ps(t[4 * h + 1], t[4 * h + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  for (int c = 0; c < 4; ++c) {
    r[c] = _mm256_permute2f128_ps(u[c], u[4 + c], 0x20);
    r[c + 4] = _mm256_permute2f128_ps(u[c], u[4 + c], 0x31);
  }
}

struct Avx2 {
  static constexpr int64_t kMR = 6, kNR = 16;
  // Measured (benchmarks/tune_gemm_avx2.sh, RESULTS.md) over K blocks of 256, 384 and 512 and A
  // blocks of 120, 240 and 480 rows: every setting within 3% of the best on the gemm and gemm_t
  // cases, 512 x 120 the best by 1-2%. A B panel is then 512 * 16 * 4 B = 32 KiB (it streams from
  // L2 with the A panel, as the AVX-512 kernel's 64 KiB one does), C is read and written once per
  // 512 of K, and an A block is 120 * 512 * 4 B = 240 KiB, within a 512 KiB L2 with room for the
  // B panels.
  static constexpr int64_t kKCMax = M23_GEMM_AVX2_KC;
  static constexpr int64_t kMC = kMR * M23_GEMM_AVX2_MC_PANELS;

  template <int64_t R>
  static void pack_lanes_contiguous(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
    for (int64_t g = 0; g < R; g += 8) {
      const int64_t load = clamp8(valid - g), store = min64(8, R - g);
      for (int64_t k = 0; k < kc; ++k) store_n(dst + k * R + g, load_n(src + k * ld + g, load), store);
    }
  }

  template <int64_t R>
  static void pack_k_contiguous(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
    for (int64_t g = 0; g < R; g += 8) {
      const int64_t store = min64(8, R - g), rows = clamp8(valid - g);
      for (int64_t k0 = 0; k0 < kc; k0 += 8) {
        const int64_t kt = min64(8, kc - k0);
        __m256 r[8];
        for (int64_t i = 0; i < 8; ++i)
          r[i] = i < rows ? load_n(src + (g + i) * ld + k0, kt) : _mm256_setzero_ps();
        transpose8(r);
        for (int64_t t = 0; t < kt; ++t) store_n(dst + (k0 + t) * R + g, r[t], store);
      }
    }
  }

  // One 8-lane part of the epilogue: full parts with plain loads/stores, edge parts masked, the
  // same arithmetic in both.
  static void store_vec(float* c, int64_t n, __m256 acc, Store mode, __m256 alpha, __m256 beta) {
    if (n <= 0) return;
    const bool full = n >= 8;
    const __m256i m = lanes8(n);
    auto load = [&] { return full ? _mm256_loadu_ps(c) : _mm256_maskload_ps(c, m); };
    __m256 v;
    if (mode == Store::kOverwrite)
      v = _mm256_mul_ps(acc, alpha);
    else if (mode == Store::kBlend)
      v = _mm256_fmadd_ps(load(), beta, _mm256_mul_ps(acc, alpha));
    else
      v = _mm256_fmadd_ps(acc, alpha, load());
    if (full)
      _mm256_storeu_ps(c, v);
    else
      _mm256_maskstore_ps(c, m, v);
  }

  static void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b, float* c,
                           int64_t ldc, int64_t rows, int64_t cols, Store mode, float alpha, float beta,
                           const PrefetchRows& pf, LinePrefetcher& bnext, int64_t bsteps) {
    // C is written after the whole K loop: fetch its lines now so that the stores do not wait on DRAM.
    for (int64_t i = 0; i < rows; ++i) {
      _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc), _MM_HINT_T0);
      _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc + kNR - 1), _MM_HINT_T0);
    }
    LinePrefetcher next(pf);
    __m256 acc0[kMR], acc1[kMR];
#pragma GCC unroll 6
    for (int i = 0; i < kMR; ++i) acc0[i] = acc1[i] = _mm256_setzero_ps();
#pragma GCC unroll 2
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
      next.step();
      next.step();
      if (k < bsteps) bnext.step();
    }
    const __m256 va = _mm256_set1_ps(alpha), vb = _mm256_set1_ps(beta);
#pragma GCC unroll 6
    for (int i = 0; i < kMR; ++i) {
      if (i < rows) {
        store_vec(c + i * ldc, cols, acc0[i], mode, va, vb);
        store_vec(c + i * ldc + 8, cols - 8, acc1[i], mode, va, vb);
      }
    }
  }
};

}  // namespace

const BlockedKernel& gemm_avx2_kernel() {
  static const BlockedKernel k = Blocked<Avx2>::table();
  return k;
}

}  // namespace m23::kernels::detail

#pragma GCC pop_options
