// AVX-512 fp32 GEMM for one block of C (gemm.cpp splits C across threads), after the BLIS design:
//
//   for jc in N by kNC:                 B block (kc, nc) packed once per K block, lives in L2/L3
//     for pc in K by kc:                one K block; the first one applies beta, later ones add
//       pack op(B)[pc:pc+kc, jc:jc+nc] into panels (kc, kNR)
//       for ic in M by kMC:             A block (mc, kc) packed, lives in L2
//         pack op(A)[ic:ic+mc, pc:pc+kc] into panels (kc, kMR)
//         for jr in nc by kNR:          B panel (kc, kNR) stays in L1 across the ir loop
//           for ir in mc by kMR:        A panel (kc, kMR) streams from L2
//             micro-kernel: C[kMR, kNR] (+)= A panel * B panel, accumulators in 28 zmm registers
//
// Blocking constants (Zen 5: 48 KiB L1D, 1 MiB L2 per core, 2 FMA pipes x 4-cycle latency):
//   kMR x kNR = 14 x 32: 28 accumulators + 2 B vectors + 1 broadcast A = 31 of the 32 zmm registers;
//     per k: 2 vector loads + 14 broadcasts for 28 FMAs (14 cycles at 2 FMA/cycle), and 28
//     independent chains cover the 8 FMAs in flight the pipes need, three times over.
//   kKCMax = 256: a B panel is 256 * 32 * 4 B = 32 KiB, two thirds of L1, leaving room for the A
//     panel streaming through (14 KiB). K > kKCMax is cut into equal blocks <= kKCMax (a function
//     of K only, so the sum order of every element is the same for any split of C).
//   kMC = 14 * 24 = 336: an A block is 336 * 256 * 4 B = 336 KiB, a third of L2 (the B panel being
//     streamed through L2 and the C tiles need the rest).
//   kNC = 4096: a B block of up to 4 MiB stays in L3; N <= kNC (all m23 shapes) packs A only once.
//
// Packing makes every operand layout one case for the micro-kernel: a panel holds kc rows of R
// lanes (R = kMR for A, kNR for B), lane fastest, zero-padded past the matrix edge. A source whose
// lanes are contiguous (A^T as stored, B as stored) is copied row by row; one whose K is contiguous
// (A as stored, B^T as stored) is transposed 16 x 16 in registers.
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
constexpr int64_t kKCMax = 256;
constexpr int64_t kMC = kMR * 24;
constexpr int64_t kNC = 4096;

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
    _mm512_mask_storeu_ps(c, m, _mm512_fmadd_ps(_mm512_maskz_loadu_ps(m, c), beta, _mm512_mul_ps(acc, alpha)));
  } else {
    _mm512_mask_storeu_ps(c, m, _mm512_fmadd_ps(acc, alpha, _mm512_maskz_loadu_ps(m, c)));
  }
}

// Cache lines to fetch into L2 while a micro-kernel runs: the source of the A panel packed next,
// `rows` rows of `row_bytes` bytes, `stride` bytes apart. Packing reads A from DRAM; without this
// it waits on it (~10% of the time for N = 512), with it the next panel is in L2 when packed.
struct PrefetchRows {
  const char* row = nullptr;
  int64_t stride = 0, row_bytes = 0, rows = 0;
};

// Walks the lines of a PrefetchRows, one per step.
class LinePrefetcher {
 public:
  explicit LinePrefetcher(const PrefetchRows& r)
      : row_(r.row), end_(r.row + r.row_bytes), line_(align_down(r.row)), stride_(r.stride),
        row_bytes_(r.row_bytes), rows_(r.row_bytes > 0 ? r.rows : 0) {}
  void step() {
    if (rows_ <= 0) return;
    _mm_prefetch(line_, _MM_HINT_T1);
    line_ += 64;
    if (line_ >= end_) {
      row_ += stride_;
      end_ = row_ + row_bytes_;
      line_ = align_down(row_);
      --rows_;
    }
  }

 private:
  static const char* align_down(const char* p) {
    return p - (reinterpret_cast<uintptr_t>(p) & 63);
  }
  const char* row_;
  const char* end_;
  const char* line_;
  int64_t stride_, row_bytes_, rows_;
};

// The micro-kernel. a is an A panel (kc, kMR), b a B panel (kc, kNR), both 64-byte aligned;
// c points at a (rows, cols) tile of C with row stride ldc, rows <= kMR, and m0/m1 mask the valid
// columns of the two 16-lane halves. Padded rows/columns are computed (on zeros) but not stored.
// Two lines of `pf` are fetched per k step (a panel's source is at most 2 * kc lines).
void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b, float* c, int64_t ldc,
                  int64_t rows, __mmask16 m0, __mmask16 m1, Store mode, float alpha, float beta,
                  const PrefetchRows& pf) {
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

}  // namespace

TileShape gemm_avx512_tile() { return {kMR, kNR}; }

void gemm_avx512_block(const GemmArgs& g, int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
  if (m0 >= m1 || n0 >= n1 || g.K <= 0) return;
  const int64_t kc_max = kc_for(g.K);
  const int64_t mc_max = min64(kMC, (m1 - m0 + kMR - 1) / kMR * kMR);
  float* apack = t_apack.get(static_cast<size_t>(mc_max * kc_max));
  for (int64_t jc = n0; jc < n1; jc += kNC) {
    const int64_t nc = min64(kNC, n1 - jc);
    const int64_t npanels = (nc + kNR - 1) / kNR;
    float* bpack = t_bpack.get(static_cast<size_t>(npanels * kNR * kc_max));
    for (int64_t pc = 0; pc < g.K; pc += kc_max) {
      const int64_t kc = min64(kc_max, g.K - pc);
      const Store mode = pc > 0 ? Store::kAccumulate : (g.beta == 0.0f ? Store::kOverwrite : Store::kBlend);
      for (int64_t q = 0; q < npanels; ++q) {
        const int64_t col = jc + q * kNR, valid = min64(kNR, jc + nc - col);
        float* dst = bpack + q * kNR * kc;
        if (g.trans_b)  // B is (N, K): op(B)(k, j) = B[j * ldb + k]
          pack_k_contiguous<kNR>(g.B + col * g.ldb + pc, g.ldb, valid, kc, dst);
        else  // B is (K, N): op(B)(k, j) = B[k * ldb + j]
          pack_lanes_contiguous<kNR>(g.B + pc * g.ldb + col, g.ldb, valid, kc, dst);
      }
      const int64_t kc_next = min64(kc_max, g.K - pc - kc);  // 0 in the last K block
      for (int64_t ic = m0; ic < m1; ic += kMC) {
        const int64_t mc = min64(kMC, m1 - ic);
        const int64_t mpanels = (mc + kMR - 1) / kMR;
        // The A panel at `row`, K columns [k0, k0 + kcols): where packing reads it.
        auto a_source = [&](int64_t row, int64_t k0, int64_t kcols) {
          const int64_t valid = min64(kMR, m1 - row);
          const int64_t ld_bytes = g.lda * static_cast<int64_t>(sizeof(float));
          if (g.trans_a)  // kcols rows of `valid` floats
            return PrefetchRows{reinterpret_cast<const char*>(g.A + k0 * g.lda + row), ld_bytes,
                                valid * static_cast<int64_t>(sizeof(float)), kcols};
          return PrefetchRows{reinterpret_cast<const char*>(g.A + row * g.lda + k0), ld_bytes,
                              kcols * static_cast<int64_t>(sizeof(float)), valid};
        };
        // Panels are packed as the first B panel reaches them (q == 0), so packing reads what the
        // previous micro-kernel prefetched; the last micro-kernel of the block prefetches the first
        // panel of the next block (or of the next K block).
        for (int64_t q = 0; q < npanels; ++q) {
          const int64_t col = jc + q * kNR, cols = min64(kNR, jc + nc - col);
          const __mmask16 mk0 = lanes(clamp16(cols)), mk1 = lanes(clamp16(cols - 16));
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
            else if (q == npanels - 1 && p == mpanels - 1)
              pf = ic + kMC < m1 ? a_source(ic + kMC, pc, kc) : (kc_next > 0 ? a_source(m0, pc + kc, kc_next) : pf);
            micro_kernel(kc, a_panel, bpack + q * kNR * kc, g.C + row * g.ldc + col, g.ldc, rows, mk0, mk1, mode,
                         g.alpha, g.beta, pf);
          }
        }
      }
    }
  }
}

}  // namespace m23::kernels::detail

#pragma GCC pop_options
