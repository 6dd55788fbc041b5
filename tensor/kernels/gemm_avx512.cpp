// AVX-512 fp32 GEMM: the ISA half of the blocked kernel in gemm_blocked.h (read its header first
// for the loop nest and the packing): the register tile, the packing transposes and the
// micro-kernel, with AVX-512 instructions.
//
// Blocking constants (Zen 5: 48 KiB L1D, 1 MiB L2 per core, 2 FMA pipes x 4-cycle latency):
//   kMR x kNR = 14 x 32: 28 accumulators + 2 B vectors + 1 broadcast A = 31 of the 32 zmm registers;
//     per k: 2 vector loads + 14 broadcasts for 28 FMAs (14 cycles at 2 FMA/cycle), and 28
//     independent chains cover the 8 FMAs in flight the pipes need, three times over.
//   kKCMax = 512: a B panel is 512 * 32 * 4 B = 64 KiB, more than L1, so it streams from L2 with
//     the A panel (per k: 128 + 56 bytes in 14 cycles, far below L2's bandwidth), and C is read and
//     written once per 512 of K. Measured against 256 (B panel in L1, twice the passes over C) and
//     1024 on the gemm and gemm_t cases, 2 threads: 512 is 4-6% faster than 256 on every shape,
//     1024 no better (benchmarks/RESULTS.md). K > kKCMax is cut into equal blocks <= kKCMax (a
//     function of K only, so the sum order of every element is the same for any split of C).
//   kMC = 14 * 24 = 336: an A block is 336 * 512 * 4 B = 672 KiB, two thirds of L2, and a C block
//     (336, N) is reused K / kc times while it is still in cache (C goes to DRAM once, not once
//     per K block). It is also the largest row chunk a thread takes.
//
// Everything that executes AVX-512 instructions is compiled for it through the target pragma below,
// so this file needs no -march flag; gemm.cpp calls in here only if the CPU has AVX-512.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "tensor/kernels/gemm_blocked_deps.h"  // before the pragma: see gemm_blocked.h

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512dq,avx512vl,fma")

#include "tensor/kernels/gemm_blocked.h"

namespace m23::kernels::detail {
namespace {

constexpr int64_t kMR = 14;
constexpr int64_t kNR = 32;
inline int64_t clamp16(int64_t v) { return v < 0 ? 0 : (v > 16 ? 16 : v); }
// Mask of the first n lanes, n in [0, 16].
inline __mmask16 lanes(int64_t n) { return static_cast<__mmask16>((1u << n) - 1u); }

// The shuffles of the transpose, through their masked forms with a full mask: the plain intrinsics
// of GCC 12 pass _mm512_undefined_ps() and trip -Wmaybe-uninitialized (GCC PR 105593).
inline __m512 unpacklo(__m512 a, __m512 b) { return _mm512_mask_unpacklo_ps(a, 0xFFFF, a, b); }
inline __m512 unpackhi(__m512 a, __m512 b) { return _mm512_mask_unpackhi_ps(a, 0xFFFF, a, b); }
template <int kImm>
inline __m512 shuffle_ps(__m512 a, __m512 b) {
  return _mm512_mask_shuffle_ps(a, 0xFFFF, a, b, kImm);
}
template <int kImm>
inline __m512 shuffle_f32x4(__m512 a, __m512 b) {
  return _mm512_mask_shuffle_f32x4(a, 0xFFFF, a, b, kImm);
}

// In-register transpose: r[i] holds row i of a 16 x 16 tile on entry, column i on exit.
inline void transpose16(__m512 r[16]) {
  __m512 t[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = unpacklo(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = unpackhi(r[2 * i], r[2 * i + 1]);
  }
  // u[4q + c] holds, in 128-bit lane l, rows 4q..4q+3 of column 4l + c.
  __m512 u[16];
  for (int q = 0; q < 4; ++q) {
    u[4 * q + 0] = shuffle_ps<_MM_SHUFFLE(1, 0, 1, 0)>(t[4 * q], t[4 * q + 2]);
    u[4 * q + 1] = shuffle_ps<_MM_SHUFFLE(3, 2, 3, 2)>(t[4 * q], t[4 * q + 2]);
    u[4 * q + 2] = shuffle_ps<_MM_SHUFFLE(1, 0, 1, 0)>(t[4 * q + 1], t[4 * q + 3]);
    u[4 * q + 3] = shuffle_ps<_MM_SHUFFLE(3, 2, 3, 2)>(t[4 * q + 1], t[4 * q + 3]);
  }
  // v[8h + 2c + s]: rows 8h..8h+7 of columns (c + 8s) and (c + 4 + 8s), in 4-row quarters.
  __m512 v[16];
  for (int h = 0; h < 2; ++h)
    for (int c = 0; c < 4; ++c) {
      v[8 * h + 2 * c] = shuffle_f32x4<0x88>(u[8 * h + c], u[8 * h + 4 + c]);
      v[8 * h + 2 * c + 1] = shuffle_f32x4<0xDD>(u[8 * h + c], u[8 * h + 4 + c]);
    }
  // Column c + 4j (j = 0..3) is in v[2c + (j & 1)] and v[8 + 2c + (j & 1)], half j >> 1.
  for (int c = 0; c < 4; ++c) {
    r[c] = shuffle_f32x4<0x88>(v[2 * c], v[8 + 2 * c]);
    r[c + 8] = shuffle_f32x4<0xDD>(v[2 * c], v[8 + 2 * c]);
    r[c + 4] = shuffle_f32x4<0x88>(v[2 * c + 1], v[8 + 2 * c + 1]);
    r[c + 12] = shuffle_f32x4<0xDD>(v[2 * c + 1], v[8 + 2 * c + 1]);
  }
}

// Packs a panel whose source lanes are contiguous: element (k, r) is src[k * ld + r].
// src covers (kc, valid) with row stride ld; dst is (kc, R), lanes >= valid zero-filled.
template <int64_t R>
void pack_lanes_contiguous(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
  for (int64_t g = 0; g < R; g += 16) {
    const __mmask16 load = lanes(clamp16(valid - g)), store = lanes(min64(16, R - g));
    for (int64_t k = 0; k < kc; ++k)
      _mm512_mask_storeu_ps(dst + k * R + g, store, _mm512_maskz_loadu_ps(load, src + k * ld + g));
  }
}

// Packs a panel whose source K is contiguous: element (k, r) is src[r * ld + k].
// src covers (valid, kc) with row stride ld; dst is (kc, R), lanes >= valid zero-filled.
template <int64_t R>
void pack_k_contiguous(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
  for (int64_t g = 0; g < R; g += 16) {
    const __mmask16 store = lanes(min64(16, R - g));
    const int64_t rows = clamp16(valid - g);
    for (int64_t k0 = 0; k0 < kc; k0 += 16) {
      const int64_t kt = min64(16, kc - k0);
      const __mmask16 load = lanes(kt);
      __m512 r[16];
      for (int64_t i = 0; i < 16; ++i)
        r[i] = i < rows ? _mm512_maskz_loadu_ps(load, src + (g + i) * ld + k0) : _mm512_setzero_ps();
      transpose16(r);
      for (int64_t t = 0; t < kt; ++t) _mm512_mask_storeu_ps(dst + (k0 + t) * R + g, store, r[t]);
    }
  }
}

// One row-half of the epilogue; full and edge tiles run the same instructions (edge ones with
// partial masks), so an element's value does not depend on where the tile boundaries fall.
inline void store_vec(float* c, __mmask16 m, __m512 acc, Store mode, __m512 alpha, __m512 beta) {
  if (mode == Store::kOverwrite) {
    _mm512_mask_storeu_ps(c, m, _mm512_mul_ps(acc, alpha));
  } else if (mode == Store::kBlend) {
    _mm512_mask_storeu_ps(c, m,
                          _mm512_fmadd_ps(_mm512_maskz_loadu_ps(m, c), beta, _mm512_mul_ps(acc, alpha)));
  } else {
    _mm512_mask_storeu_ps(c, m, _mm512_fmadd_ps(acc, alpha, _mm512_maskz_loadu_ps(m, c)));
  }
}

// The micro-kernel. a is an A panel (kc, kMR), b a B panel (kc, kNR), both 64-byte aligned;
// c points at a (rows, cols) tile of C with row stride ldc, rows <= kMR, and m0/m1 mask the valid
// columns of the two 16-lane halves. Padded rows/columns are computed (on zeros) but not stored.
// Two lines of `pf` are fetched per k step (a panel's source is at most 2 * kc lines), and
// `bsteps` (<= kc) lines of the longer stream `bnext`, which spans many calls.
void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b, float* c, int64_t ldc,
                  int64_t rows, __mmask16 m0, __mmask16 m1, Store mode, float alpha, float beta,
                  const PrefetchRows& pf, LinePrefetcher& bnext, int64_t bsteps) {
  // C is written after the whole K loop: fetch its lines now so that the stores do not wait on DRAM.
  for (int64_t i = 0; i < rows; ++i) {
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc + kNR - 1), _MM_HINT_T0);
  }
  LinePrefetcher next(pf);
  __m512 acc0[kMR], acc1[kMR];
#pragma GCC unroll 14
  for (int i = 0; i < kMR; ++i) acc0[i] = acc1[i] = _mm512_setzero_ps();
#pragma GCC unroll 2
  for (int64_t k = 0; k < kc; ++k) {
    const __m512 b0 = _mm512_load_ps(b), b1 = _mm512_load_ps(b + 16);
#pragma GCC unroll 14
    for (int i = 0; i < kMR; ++i) {
      const __m512 ai = _mm512_set1_ps(a[i]);
      acc0[i] = _mm512_fmadd_ps(ai, b0, acc0[i]);
      acc1[i] = _mm512_fmadd_ps(ai, b1, acc1[i]);
    }
    a += kMR;
    b += kNR;
    next.step();
    next.step();
    if (k < bsteps) bnext.step();
  }
  const __m512 va = _mm512_set1_ps(alpha), vb = _mm512_set1_ps(beta);
#pragma GCC unroll 14
  for (int i = 0; i < kMR; ++i) {
    if (i < rows) {
      store_vec(c + i * ldc, m0, acc0[i], mode, va, vb);
      store_vec(c + i * ldc + 16, m1, acc1[i], mode, va, vb);
    }
  }
}

struct Avx512 {
  static constexpr int64_t kMR = detail::kMR, kNR = detail::kNR;
  static constexpr int64_t kKCMax = 512, kMC = kMR * 24;
  template <int64_t R>
  static void pack_lanes_contiguous(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
    detail::pack_lanes_contiguous<R>(src, ld, valid, kc, dst);
  }
  template <int64_t R>
  static void pack_k_contiguous(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
    detail::pack_k_contiguous<R>(src, ld, valid, kc, dst);
  }
  static void micro_kernel(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t rows,
                           int64_t cols, Store mode, float alpha, float beta, const PrefetchRows& pf,
                           LinePrefetcher& bnext, int64_t bsteps) {
    detail::micro_kernel(kc, a, b, c, ldc, rows, lanes(clamp16(cols)), lanes(clamp16(cols - 16)), mode, alpha,
                         beta, pf, bnext, bsteps);
  }
};

}  // namespace

const BlockedKernel& gemm_avx512_kernel() {
  static const BlockedKernel k = Blocked<Avx512>::table();
  return k;
}

}  // namespace m23::kernels::detail

#pragma GCC pop_options
