// AVX-512 fp32 GEMM, after the GotoBLAS/BLIS design, in the loop orders that suit m23's shapes.
//
// Tall C (forward and input-gradient products: M = 6304 token rows, N and K of 512..1536):
//   pack op(B)[:, n0:n1] once (<= 4 MiB), shared by the threads: panels (kc, kNR) per K block (L3)
//   for each row chunk of C a thread takes (gemm.cpp hands them out):
//     for ic in the chunk by kMC:         C block (mc, n) stays in L2/L3 across the K blocks
//       for pc in K by kc:                first K block applies beta, later ones accumulate
//         for jr in n by kNR:             B panel (kc, kNR) stays in L1/L2 across the ir loop
//           for ir in mc by kMR:          A panel (kc, kMR), packed at jr = 0, then from L2
//             micro-kernel: C[kMR, kNR] (+)= A panel * B panel, accumulators in 28 zmm
// Short C or deep K (weight gradients: M, N of 512..1536, K = 6304), gemm_avx512_block:
//   for pc in K by kc: pack op(B)[pc block, n0:n1] (in L2; the next one is prefetched meanwhile
//   when it fits in half of L2),
//   then the ic / jr / ir loops above over all the block's rows.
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
// Packing makes every operand layout one case for the micro-kernel: a panel holds kc rows of R
// lanes (R = kMR for A, kNR for B), lane fastest, zero-padded past the matrix edge. A source whose
// lanes are contiguous (A^T as stored, B as stored) is copied row by row; one whose K is contiguous
// (A as stored, B^T as stored) is transposed 16 x 16 in registers. A panels are packed just before
// their first use, from lines the previous micro-kernel prefetched into L2, so that reading A from
// DRAM overlaps the FMAs.
//
// Everything that executes AVX-512 instructions is compiled for it through the target pragma below,
// so this file needs no -march flag; gemm.cpp calls in here only if the CPU has AVX-512.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "tensor/kernels/gemm_internal.h"
#include "tensor/memory.h"

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512dq,avx512vl,fma")

namespace m23::kernels::detail {
namespace {

constexpr int64_t kMR = 14;
constexpr int64_t kNR = 32;
constexpr int64_t kKCMax = 512;
constexpr int64_t kMC = kMR * 24;

inline int64_t min64(int64_t a, int64_t b) { return a < b ? a : b; }
inline int64_t clamp16(int64_t v) { return v < 0 ? 0 : (v > 16 ? 16 : v); }
// Mask of the first n lanes, n in [0, 16].
inline __mmask16 lanes(int64_t n) { return static_cast<__mmask16>((1u << n) - 1u); }

// K block size: the largest equal split of K into blocks of at most kKCMax.
inline int64_t kc_for(int64_t K) {
  const int64_t blocks = (K + kKCMax - 1) / kKCMax;
  return (K + blocks - 1) / blocks;
}

// A grow-only, 64-byte aligned buffer from the caching allocator. One per thread and operand: after
// the first call of a given size, packing touches only pages it touched before (no page faults).
class PackBuffer {
 public:
  PackBuffer() = default;
  PackBuffer(const PackBuffer&) = delete;
  PackBuffer& operator=(const PackBuffer&) = delete;
  ~PackBuffer() { release(); }

  float* get(size_t nfloats) {
    if (nfloats > cap_) {
      release();
      // Grow by at least 1.5x so that slowly growing shapes do not reallocate every call.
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

// How a micro-kernel writes its tile: C = alpha*acc (first K block, beta == 0: C is not read),
// C = beta*C + alpha*acc (first K block), C = C + alpha*acc (later K blocks).
enum class Store { kOverwrite, kBlend, kAccumulate };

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

// Cache lines to fetch into L2 while micro-kernels run: the source of the A panel (or of the B
// block) packed next, `rows` rows of `row_bytes` bytes, `stride` bytes apart. Packing reads its
// source from DRAM; without this it waits on it (~10% of the time for N = 512; more for the B
// blocks of deep, narrow products), with it the source is in L2 when packed.
struct PrefetchRows {
  const char* row = nullptr;
  int64_t stride = 0, row_bytes = 0, rows = 0;
  int64_t lines() const { return row_bytes > 0 ? rows * (row_bytes / 64 + 2) : 0; }  // upper bound
};

// Walks the lines of a PrefetchRows, one per step. Addresses are kept as integers: the cursor may
// run past the end of the array, which pointer arithmetic may not.
class LinePrefetcher {
 public:
  LinePrefetcher() = default;
  explicit LinePrefetcher(const PrefetchRows& r)
      : row_(reinterpret_cast<uintptr_t>(r.row)),
        end_(row_ + static_cast<uintptr_t>(r.row_bytes)),
        line_(row_ & ~uintptr_t{63}),
        stride_(static_cast<uintptr_t>(r.stride)),
        row_bytes_(static_cast<uintptr_t>(r.row_bytes)),
        rows_(r.row_bytes > 0 ? r.rows : 0) {}
  void step() {
    if (rows_ <= 0) return;
    _mm_prefetch(reinterpret_cast<const char*>(line_), _MM_HINT_T1);
    line_ += 64;
    if (line_ >= end_) {
      row_ += stride_;
      end_ = row_ + row_bytes_;
      line_ = row_ & ~uintptr_t{63};
      --rows_;
    }
  }

 private:
  uintptr_t row_ = 0, end_ = 0, line_ = 0, stride_ = 0, row_bytes_ = 0;
  int64_t rows_ = 0;
};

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

// Packed op(B)[k0:k1, n0:n1] is at most this many floats (4 MiB): it is re-read from L3 by every
// row chunk, so it must stay there. Deeper products run in K ranges of whole K blocks.
constexpr int64_t kPackedBMax = int64_t{1} << 20;
// The next B block is prefetched into L2 only if it takes at most half of it.
constexpr int64_t kPrefetchBMax = int64_t{512} << 10;

// The packed op(B)[r.k0:r.k1, r.n0:r.n1]: per K block (start pc, depth kc), its panels (kc, kNR)
// in column order. Panel q of the block at pc starts at (pc - k0) * npanels * kNR + q * kc * kNR
// (the blocks before it hold pc - k0 rows in all).
struct PackedBLayout {
  int64_t kc_max, npanels, kblocks;
  PackedBLayout(const GemmArgs& g, const BRange& r)
      : kc_max(kc_for(g.K)),
        npanels((r.n1 - r.n0 + kNR - 1) / kNR),
        kblocks((r.k1 - r.k0 + kc_max - 1) / kc_max) {}
  int64_t offset(const BRange& r, int64_t pc, int64_t kc, int64_t q) const {
    return (pc - r.k0) * npanels * kNR + q * kc * kNR;
  }
};

}  // namespace

TileShape gemm_avx512_tile() { return {kMR, kNR, kMC}; }

int64_t gemm_avx512_k_range(const GemmArgs& g, int64_t ncols) {
  const int64_t kc = kc_for(g.K), panel_cols = (ncols + kNR - 1) / kNR * kNR;
  const int64_t blocks = kPackedBMax / (kc * panel_cols);
  return blocks < 1 ? kc : blocks * kc;
}

float* gemm_avx512_b_buffer(size_t floats) { return t_bpack.get(floats); }

size_t gemm_avx512_packed_b_floats(const GemmArgs& g, const BRange& r) {
  const PackedBLayout L(g, r);
  return static_cast<size_t>((r.k1 - r.k0) * L.npanels * kNR);
}

void gemm_avx512_pack_b(const GemmArgs& g, const BRange& r, float* bpack, int64_t part, int64_t parts) {
  const PackedBLayout L(g, r);
  const int64_t total = L.kblocks * L.npanels;
  for (int64_t t = total * part / parts; t < total * (part + 1) / parts; ++t) {
    const int64_t pc = r.k0 + (t / L.npanels) * L.kc_max, kc = min64(L.kc_max, r.k1 - pc), q = t % L.npanels;
    const int64_t col = r.n0 + q * kNR, valid = min64(kNR, r.n1 - col);
    float* dst = bpack + L.offset(r, pc, kc, q);
    if (g.trans_b)  // B is (N, K): op(B)(k, j) = B[j * ldb + k]
      pack_k_contiguous<kNR>(g.B + col * g.ldb + pc, g.ldb, valid, kc, dst);
    else  // B is (K, N): op(B)(k, j) = B[k * ldb + j]
      pack_lanes_contiguous<kNR>(g.B + pc * g.ldb + col, g.ldb, valid, kc, dst);
  }
}

namespace {

// gemm_avx512_rows() with, spread over its micro-kernels, a prefetch of next_b (the source of the
// B block the caller packs next).
void rows_prefetching(const GemmArgs& g, const BRange& r, const float* bpack, int64_t m0, int64_t m1,
                      const PrefetchRows& next_b) {
  if (m0 >= m1 || r.n0 >= r.n1 || r.k0 >= r.k1) return;
  const PackedBLayout L(g, r);
  const int64_t kc_max = L.kc_max;
  const int64_t calls = (m1 - m0 + kMR - 1) / kMR * L.npanels * L.kblocks;
  LinePrefetcher bnext(next_b);
  const int64_t bsteps = min64(kc_max, (next_b.lines() + calls - 1) / calls);
  float* apack = t_apack.get(static_cast<size_t>(min64(kMC, (m1 - m0 + kMR - 1) / kMR * kMR) * kc_max));
  // The A panel at `row`, K columns [k0, k0 + kcols): where packing reads it.
  auto a_source = [&](int64_t row, int64_t k0, int64_t kcols) {
    const int64_t valid = min64(kMR, m1 - row), fsize = static_cast<int64_t>(sizeof(float));
    if (g.trans_a)  // kcols rows of `valid` floats
      return PrefetchRows{reinterpret_cast<const char*>(g.A + k0 * g.lda + row), g.lda * fsize, valid * fsize,
                          kcols};
    return PrefetchRows{reinterpret_cast<const char*>(g.A + row * g.lda + k0), g.lda * fsize, kcols * fsize,
                        valid};
  };
  for (int64_t ic = m0; ic < m1; ic += kMC) {
    const int64_t mc = min64(kMC, m1 - ic);
    const int64_t mpanels = (mc + kMR - 1) / kMR;
    for (int64_t pc = r.k0; pc < r.k1; pc += kc_max) {
      const int64_t kc = min64(kc_max, r.k1 - pc);
      const Store mode = pc > 0 ? Store::kAccumulate : (g.beta == 0.0f ? Store::kOverwrite : Store::kBlend);
      // What the last micro-kernel of this (ic, pc) prefetches: the first panel packed after it.
      PrefetchRows after;
      if (pc + kc < r.k1)
        after = a_source(ic, pc + kc, min64(kc_max, r.k1 - pc - kc));
      else if (ic + kMC < m1)
        after = a_source(ic + kMC, r.k0, min64(kc_max, r.k1 - r.k0));
      for (int64_t q = 0; q < L.npanels; ++q) {
        const int64_t col = r.n0 + q * kNR, cols = min64(kNR, r.n1 - col);
        const __mmask16 mk0 = lanes(clamp16(cols)), mk1 = lanes(clamp16(cols - 16));
        const float* b_panel = bpack + L.offset(r, pc, kc, q);
        for (int64_t p = 0; p < mpanels; ++p) {
          const int64_t row = ic + p * kMR, rows = min64(kMR, ic + mc - row);
          float* a_panel = apack + p * kMR * kc;
          if (q == 0) {
            if (g.trans_a)  // A is (K, M): op(A)(i, k) = A[k * lda + i]
              pack_lanes_contiguous<kMR>(g.A + pc * g.lda + row, g.lda, rows, kc, a_panel);
            else  // A is (M, K): op(A)(i, k) = A[i * lda + k]
              pack_k_contiguous<kMR>(g.A + row * g.lda + pc, g.lda, rows, kc, a_panel);
          }
          PrefetchRows pf;
          if (q == 0 && p + 1 < mpanels)
            pf = a_source(row + kMR, pc, kc);
          else if (q == L.npanels - 1 && p == mpanels - 1)
            pf = after;
          micro_kernel(kc, a_panel, b_panel, g.C + row * g.ldc + col, g.ldc, rows, mk0, mk1, mode, g.alpha,
                       g.beta, pf, bnext, bsteps);
        }
      }
    }
  }
}

}  // namespace

void gemm_avx512_rows(const GemmArgs& g, const BRange& r, const float* bpack, int64_t m0, int64_t m1) {
  rows_prefetching(g, r, bpack, m0, m1, PrefetchRows{});
}

void gemm_avx512_block(const GemmArgs& g, int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
  if (m0 >= m1 || n0 >= n1 || g.K <= 0) return;
  // A short C block is cheap to pass over once per K block, so pack op(B) one K block at a time
  // (it then stays in L2 for all the rows, and the next one is prefetched); a tall one is kept in
  // cache across the K blocks of a K range instead.
  const bool per_block = m1 - m0 <= 3 * kMC;
  const int64_t krange = per_block ? kc_for(g.K) : gemm_avx512_k_range(g, n1 - n0);
  const int64_t fsize = static_cast<int64_t>(sizeof(float));
  // Where packing reads op(B)[k0:k1, n0:n1].
  auto b_source = [&](int64_t k0, int64_t k1) {
    if (g.trans_b)  // n1 - n0 rows of k1 - k0 floats
      return PrefetchRows{reinterpret_cast<const char*>(g.B + n0 * g.ldb + k0), g.ldb * fsize,
                          (k1 - k0) * fsize, n1 - n0};
    return PrefetchRows{reinterpret_cast<const char*>(g.B + k0 * g.ldb + n0), g.ldb * fsize,
                        (n1 - n0) * fsize, k1 - k0};
  };
  for (int64_t k0 = 0; k0 < g.K; k0 += krange) {
    const BRange r{k0, min64(g.K, k0 + krange), n0, n1};
    float* bpack = t_bpack.get(gemm_avx512_packed_b_floats(g, r));
    gemm_avx512_pack_b(g, r, bpack, 0, 1);
    // One K block of B at a time is small (<= 512 KiB here): fetch the next one into L2 meanwhile.
    PrefetchRows next_b;
    if (per_block && r.k1 < g.K && (n1 - n0) * krange * fsize <= kPrefetchBMax)
      next_b = b_source(r.k1, min64(g.K, r.k1 + krange));
    rows_prefetching(g, r, bpack, m0, m1, next_b);
  }
}

}  // namespace m23::kernels::detail

#pragma GCC pop_options
