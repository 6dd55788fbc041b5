#pragma once
// The blocked GEMM both x86 kernels share (after the GotoBLAS/BLIS design, in the loop orders that
// suit m23's shapes), as a template over the instruction set. Internal to tensor/kernels: included
// only by gemm_avx512.cpp and gemm_avx2.cpp, each after its `#pragma GCC target`, so that every
// function here is compiled for that file's ISA.
//
// Tall C (forward and input-gradient products: M = 6304 token rows, N and K of 512..1536):
//   pack op(B)[:, n0:n1] once (<= 4 MiB), shared by the threads: panels (kc, NR) per K block (L3)
//   for each row chunk of C a thread takes (gemm.cpp hands them out):
//     for ic in the chunk by MC:          C block (mc, n) stays in L2/L3 across the K blocks
//       for pc in K by kc:                first K block applies beta, later ones accumulate
//         for jr in n by NR:              B panel (kc, NR) stays in L1/L2 across the ir loop
//           for ir in mc by MR:           A panel (kc, MR), packed at jr = 0, then from L2
//             micro-kernel: C[MR, NR] (+)= A panel * B panel, accumulators in registers
// Short C or deep K (weight gradients: M, N of 512..1536, K = 6304), Blocked::block:
//   for pc in K by kc: pack op(B)[pc block, n0:n1] (in L2; the next one is prefetched meanwhile
//   when it fits in half of L2), then the ic / jr / ir loops above over all the block's rows.
//
// Packing makes every operand layout one case for the micro-kernel: a panel holds kc rows of R
// lanes (R = MR for A, NR for B), lane fastest, zero-padded past the matrix edge. A source whose
// lanes are contiguous (A^T as stored, B as stored) is copied row by row; one whose K is contiguous
// (A as stored, B^T as stored) is transposed in registers. A panels are packed just before their
// first use, from lines the previous micro-kernel prefetched into L2, so that reading A from DRAM
// overlaps the FMAs.
//
// K blocking depends on K alone (equal blocks of at most kKCMax), and every C element is summed by
// the same instructions in the same order wherever its block of C starts: the result does not
// depend on how gemm.cpp splits C over threads.
//
// An ISA is a struct with
//   kMR, kNR, kKCMax, kMC                       register tile, K block, rows per A block
//   pack_lanes_contiguous<R>(src, ld, valid, kc, dst)   element (k, r) = src[k * ld + r]
//   pack_k_contiguous<R>(src, ld, valid, kc, dst)       element (k, r) = src[r * ld + k]
//     (src covers `valid` <= R lanes; dst is (kc, R), lanes >= valid zero-filled)
//   micro_kernel(kc, a, b, c, ldc, rows, cols, Store, alpha, beta, pf, bnext, bsteps)
//     C[rows, cols] (+)= A panel (kc, MR) * B panel (kc, NR); steps `pf` twice and `bnext` once
//     (while k < bsteps) per k, and computes padded rows/columns on zeros without storing them.
//
// Everything this file needs from other headers comes from gemm_blocked_deps.h, which the ISA file
// includes *before* its target pragma: a header first included under the pragma would compile its
// inline functions for that ISA, and the linker may keep that copy for the whole program.
#include "tensor/kernels/gemm_blocked_deps.h"

namespace m23::kernels::detail {
namespace {

inline int64_t min64(int64_t a, int64_t b) { return a < b ? a : b; }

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

// How a micro-kernel writes its tile: C = alpha*acc (first K block, beta == 0: C is not read),
// C = beta*C + alpha*acc (first K block), C = C + alpha*acc (later K blocks). Full and edge tiles
// run the same arithmetic, so an element's value does not depend on where tile boundaries fall.
enum class Store { kOverwrite, kBlend, kAccumulate };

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

// Packed op(B)[k0:k1, n0:n1] is at most this many floats (4 MiB): it is re-read from L3 by every
// row chunk, so it must stay there. Deeper products run in K ranges of whole K blocks.
constexpr int64_t kPackedBMax = int64_t{1} << 20;
// The next B block is prefetched into L2 only if it takes at most half of it.
constexpr int64_t kPrefetchBMax = int64_t{512} << 10;

template <class Isa>
class Blocked {
 public:
  static constexpr int64_t kMR = Isa::kMR, kNR = Isa::kNR, kKCMax = Isa::kKCMax, kMC = Isa::kMC;

  static TileShape tile() { return {kMR, kNR, kMC}; }

  // K block size: the largest equal split of K into blocks of at most kKCMax.
  static int64_t kc_for(int64_t K) {
    const int64_t blocks = (K + kKCMax - 1) / kKCMax;
    return (K + blocks - 1) / blocks;
  }

  static int64_t k_range(const GemmArgs& g, int64_t ncols) {
    const int64_t kc = kc_for(g.K), panel_cols = (ncols + kNR - 1) / kNR * kNR;
    const int64_t blocks = kPackedBMax / (kc * panel_cols);
    return blocks < 1 ? kc : blocks * kc;
  }

  static float* b_buffer(size_t floats) { return bpack_buffer().get(floats); }

  static size_t packed_b_floats(const GemmArgs& g, const BRange& r) {
    const Layout L(g, r);
    return static_cast<size_t>((r.k1 - r.k0) * L.npanels * kNR);
  }

  static void pack_b(const GemmArgs& g, const BRange& r, float* bpack, int64_t part, int64_t parts) {
    const Layout L(g, r);
    const int64_t total = L.kblocks * L.npanels;
    for (int64_t t = total * part / parts; t < total * (part + 1) / parts; ++t) {
      const int64_t pc = r.k0 + (t / L.npanels) * L.kc_max, kc = min64(L.kc_max, r.k1 - pc),
                    q = t % L.npanels;
      const int64_t col = r.n0 + q * kNR, valid = min64(kNR, r.n1 - col);
      float* dst = bpack + L.offset(r, pc, kc, q);
      if (g.trans_b)  // B is (N, K): op(B)(k, j) = B[j * ldb + k]
        Isa::template pack_k_contiguous<kNR>(g.B + col * g.ldb + pc, g.ldb, valid, kc, dst);
      else  // B is (K, N): op(B)(k, j) = B[k * ldb + j]
        Isa::template pack_lanes_contiguous<kNR>(g.B + pc * g.ldb + col, g.ldb, valid, kc, dst);
    }
  }

  static void rows(const GemmArgs& g, const BRange& r, const float* bpack, int64_t m0, int64_t m1) {
    rows_prefetching(g, r, bpack, m0, m1, PrefetchRows{});
  }

  static void block(const GemmArgs& g, int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
    if (m0 >= m1 || n0 >= n1 || g.K <= 0) return;
    // A short C block is cheap to pass over once per K block, so pack op(B) one K block at a time
    // (it then stays in L2 for all the rows, and the next one is prefetched); a tall one is kept in
    // cache across the K blocks of a K range instead.
    const bool per_block = m1 - m0 <= 3 * kMC;
    const int64_t krange = per_block ? kc_for(g.K) : k_range(g, n1 - n0);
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
      float* bpack = b_buffer(packed_b_floats(g, r));
      pack_b(g, r, bpack, 0, 1);
      // One K block of B at a time is small (<= 512 KiB here): fetch the next one into L2 meanwhile.
      PrefetchRows next_b;
      if (per_block && r.k1 < g.K && (n1 - n0) * krange * fsize <= kPrefetchBMax)
        next_b = b_source(r.k1, min64(g.K, r.k1 + krange));
      rows_prefetching(g, r, bpack, m0, m1, next_b);
    }
  }

  // The table gemm.cpp dispatches through.
  static BlockedKernel table() {
    return {tile(), &k_range, &packed_b_floats, &b_buffer, &pack_b, &rows, &block};
  }

 private:
  static PackBuffer& apack_buffer() {
    static thread_local PackBuffer buf;
    return buf;
  }
  static PackBuffer& bpack_buffer() {
    static thread_local PackBuffer buf;
    return buf;
  }

  // The packed op(B)[r.k0:r.k1, r.n0:r.n1]: per K block (start pc, depth kc), its panels (kc, kNR)
  // in column order. Panel q of the block at pc starts at (pc - k0) * npanels * kNR + q * kc * kNR
  // (the blocks before it hold pc - k0 rows in all).
  struct Layout {
    int64_t kc_max, npanels, kblocks;
    Layout(const GemmArgs& g, const BRange& r)
        : kc_max(kc_for(g.K)),
          npanels((r.n1 - r.n0 + kNR - 1) / kNR),
          kblocks((r.k1 - r.k0 + kc_max - 1) / kc_max) {}
    int64_t offset(const BRange& r, int64_t pc, int64_t kc, int64_t q) const {
      return (pc - r.k0) * npanels * kNR + q * kc * kNR;
    }
  };

  // rows() with, spread over its micro-kernels, a prefetch of next_b (the source of the B block
  // the caller packs next).
  static void rows_prefetching(const GemmArgs& g, const BRange& r, const float* bpack, int64_t m0, int64_t m1,
                               const PrefetchRows& next_b) {
    if (m0 >= m1 || r.n0 >= r.n1 || r.k0 >= r.k1) return;
    const Layout L(g, r);
    const int64_t kc_max = L.kc_max;
    const int64_t calls = (m1 - m0 + kMR - 1) / kMR * L.npanels * L.kblocks;
    LinePrefetcher bnext(next_b);
    const int64_t bsteps = min64(kc_max, (next_b.lines() + calls - 1) / calls);
    float* apack =
        apack_buffer().get(static_cast<size_t>(min64(kMC, (m1 - m0 + kMR - 1) / kMR * kMR) * kc_max));
    // The A panel at `row`, K columns [k0, k0 + kcols): where packing reads it.
    auto a_source = [&](int64_t row, int64_t k0, int64_t kcols) {
      const int64_t valid = min64(kMR, m1 - row), fsize = static_cast<int64_t>(sizeof(float));
      if (g.trans_a)  // kcols rows of `valid` floats
        return PrefetchRows{reinterpret_cast<const char*>(g.A + k0 * g.lda + row), g.lda * fsize,
                            valid * fsize, kcols};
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
          const float* b_panel = bpack + L.offset(r, pc, kc, q);
          for (int64_t p = 0; p < mpanels; ++p) {
            const int64_t row = ic + p * kMR, rows = min64(kMR, ic + mc - row);
            float* a_panel = apack + p * kMR * kc;
            if (q == 0) {
              if (g.trans_a)  // A is (K, M): op(A)(i, k) = A[k * lda + i]
                Isa::template pack_lanes_contiguous<kMR>(g.A + pc * g.lda + row, g.lda, rows, kc, a_panel);
              else  // A is (M, K): op(A)(i, k) = A[i * lda + k]
                Isa::template pack_k_contiguous<kMR>(g.A + row * g.lda + pc, g.lda, rows, kc, a_panel);
            }
            PrefetchRows pf;
            if (q == 0 && p + 1 < mpanels)
              pf = a_source(row + kMR, pc, kc);
            else if (q == L.npanels - 1 && p == mpanels - 1)
              pf = after;
            Isa::micro_kernel(kc, a_panel, b_panel, g.C + row * g.ldc + col, g.ldc, rows, cols, mode, g.alpha,
                              g.beta, pf, bnext, bsteps);
          }
        }
      }
    }
  }
};

}  // namespace
}  // namespace m23::kernels::detail
