// GEMM dispatch: picks the kernel for this CPU once, handles the degenerate cases, and splits C
// across the OpenMP threads.
//
// Threads get disjoint rectangles of C and each runs the whole K loop of its rectangle, so no sum is
// ever split across threads; with K blocking fixed by K alone (see gemm_blocked.h), every element
// is computed by the same instructions in the same order for any thread count: bitwise identical.
#include "tensor/kernels/gemm.h"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <string>

#include "tensor/cpu.h"
#include "tensor/error.h"
#include "tensor/kernels/gemm_internal.h"
#include "tensor/threads.h"

namespace m23::kernels {
namespace {

using detail::GemmArgs;
using detail::TileShape;

// The ISA whose kernel gemm() runs; Isa::kGeneric is the Eigen reference. M23_GEMM=eigen|avx2|avx512
// forces one kernel (benchmarks, debugging a suspected kernel bug); otherwise it is cpu_isa()
// (M23_ISA, else the widest ISA the CPU has).
Isa pick_kernel() {
  const char* force = std::getenv("M23_GEMM");
  if (!force || !*force) return cpu_isa();
  const std::string f = force;
  if (f == "eigen") return Isa::kGeneric;
  M23_CHECK(f == "avx2" || f == "avx512", "M23_GEMM='{}': expected eigen, avx2 or avx512", f);
  return parse_isa(f, "M23_GEMM");
}

Isa kernel() {
  static const Isa k = [] {
    const Isa picked = pick_kernel();
    if (picked == Isa::kGeneric) detail::gemm_reference_single_threaded();  // see gemm_internal.h
    return picked;
  }();
  return k;
}

// Below this many multiply-adds a GEMM runs on one thread: waking the second thread (several us)
// would cost more than it saves. 2^21 MACs take ~10 us on one Zen 5 core.
constexpr int64_t kMinParallelMacs = int64_t{1} << 21;

// C = beta * C (beta == 0: C = 0 without reading it), for K == 0 or alpha == 0.
// C is (M, N) with row stride ldc.
void scale_c(int64_t M, int64_t N, float beta, float* C, int64_t ldc) {
  for (int64_t i = 0; i < M; ++i) {
    float* c = C + i * ldc;
    if (beta == 0.0f)
      std::memset(c, 0, static_cast<size_t>(N) * sizeof(float));
    else if (beta != 1.0f)
      for (int64_t j = 0; j < N; ++j) c[j] *= beta;
  }
}

// Splits C into tm x tn thread rectangles, tm * tn = threads, aligned to the register tile. Each
// thread packs the A rows and B columns of its rectangle, so the split that packs least wins:
// A is packed tn times, B tm times, cost ~ tn*M + tm*N (times K).
struct Split {
  int64_t tm = 1, tn = 1;
  int64_t rows = 0, cols = 0;  // rows / columns per rectangle, multiples of the tile
};

Split split_c(int64_t M, int64_t N, int threads, TileShape tile) {
  const int64_t mtiles = (M + tile.mr - 1) / tile.mr, ntiles = (N + tile.nr - 1) / tile.nr;
  Split best;
  double best_cost = -1.0;
  for (int64_t tm = 1; tm <= threads; ++tm) {
    if (threads % tm) continue;
    const int64_t tn = threads / tm;
    if (tm > mtiles || tn > ntiles) continue;
    const int64_t rows = (mtiles + tm - 1) / tm * tile.mr, cols = (ntiles + tn - 1) / tn * tile.nr;
    // The busiest thread's work plus its packing: the split is only as fast as its largest part.
    const double cost = static_cast<double>(rows) * static_cast<double>(cols) +
                        0.0625 * (static_cast<double>(tn) * M + static_cast<double>(tm) * N);
    if (best_cost < 0 || cost < best_cost) {
      best_cost = cost;
      best = {tm, tn, rows, cols};
    }
  }
  if (best_cost < 0) best = {1, 1, mtiles * tile.mr, ntiles * tile.nr};
  return best;
}

using BlockFn = void (*)(const GemmArgs&, int64_t, int64_t, int64_t, int64_t);

int threads_for(const GemmArgs& g) {
  if (g.M * g.N * g.K < kMinParallelMacs || omp_in_parallel()) return 1;
  return num_threads();
}

// Static split: each thread runs `block` (which packs its own operands) on its rectangle of C.
void run_static(const GemmArgs& g, BlockFn block, TileShape tile, int threads) {
  if (threads == 1) {
    block(g, 0, g.M, 0, g.N);
    return;
  }
  const Split s = split_c(g.M, g.N, threads, tile);
  const int64_t parts = s.tm * s.tn;
#pragma omp parallel num_threads(static_cast <int>(parts))
  {
    // If OpenMP gives fewer threads than asked for, the threads it gives take the rest in turn.
    for (int64_t t = omp_get_thread_num(); t < parts; t += omp_get_num_threads()) {
      const int64_t m0 = (t / s.tn) * s.rows, n0 = (t % s.tn) * s.cols;
      block(g, m0, std::min(g.M, m0 + s.rows), n0, std::min(g.N, n0 + s.cols));
    }
  }
}

// Smallest row chunk handed out, in register tiles: smaller ones would re-read packed B from L3
// for too little work.
constexpr int64_t kMinChunkTiles = 2;

// A blocked kernel (gemm_blocked.h). Tall C (>= 2 * tile.mc rows per thread) with op(B) small
// enough to pack whole (all of m23's forward products): the threads pack op(B) together (each a
// share of the panels), then take rows of C in chunks from a shared counter, largest first
// (tile.mc rows) and shrinking as the rows run out, so that a thread the OS delays leaves its
// remaining rows to the others instead of keeping them all waiting. Otherwise (short C: every
// chunk would re-read op(B) for little work; deep K, as in weight gradients: op(B) is better
// packed per K block, see Blocked::block) C is split statically.
void run_blocked(const GemmArgs& g, const detail::BlockedKernel& kern) {
  const TileShape tile = kern.tile;
  const int threads = threads_for(g);
  const int64_t mtiles = (g.M + tile.mr - 1) / tile.mr;
  const int64_t krange = kern.k_range(g, g.N);
  if (threads > 1 && (mtiles * tile.mr < 2 * tile.mc * threads || krange < g.K)) {
    run_static(g, kern.block, tile, threads);
    return;
  }
  if (threads == 1) {
    kern.block(g, 0, g.M, 0, g.N);
    return;
  }
  const int64_t max_chunk = std::max<int64_t>(1, tile.mc / tile.mr);
  for (int64_t k0 = 0; k0 < g.K; k0 += krange) {
    const detail::BRange r{k0, std::min(g.K, k0 + krange), 0, g.N};
    float* bpack = kern.b_buffer(kern.packed_b_floats(g, r));
    std::atomic<int64_t> next{0};  // first row tile not yet taken
#pragma omp parallel num_threads(threads)
    {
      const int64_t parts = omp_get_num_threads();
      kern.pack_b(g, r, bpack, omp_get_thread_num(), parts);
#pragma omp barrier
      for (;;) {
        int64_t start = next.load(std::memory_order_relaxed), chunk = 0;
        do {
          if (start >= mtiles) break;
          chunk = std::clamp((mtiles - start) / (2 * parts), kMinChunkTiles, max_chunk);
        } while (!next.compare_exchange_weak(start, start + chunk, std::memory_order_relaxed));
        if (start >= mtiles) break;
        kern.rows(g, r, bpack, start * tile.mr, std::min(g.M, (start + chunk) * tile.mr));
      }
    }
  }
}

}  // namespace

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  M23_CHECK(M >= 0 && N >= 0 && K >= 0, "gemm: negative size M={} N={} K={}", M, N, K);
  if (M == 0 || N == 0) return;
  M23_CHECK(ldc >= N, "gemm: ldc={} < N={}", ldc, N);
  M23_CHECK(K == 0 || (lda >= (trans_a ? M : K) && ldb >= (trans_b ? K : N)),
            "gemm: lda={} / ldb={} smaller than the rows of A{} ({}) / B{} ({})", lda, ldb,
            trans_a ? "^T" : "", trans_a ? M : K, trans_b ? "^T" : "", trans_b ? K : N);
  if (K == 0 || alpha == 0.0f) {
    scale_c(M, N, beta, C, ldc);
    return;
  }
  const GemmArgs g{trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc};
  switch (kernel()) {
    case Isa::kAvx512:
      run_blocked(g, detail::gemm_avx512_kernel());
      return;
    case Isa::kAvx2:
      run_blocked(g, detail::gemm_avx2_kernel());
      return;
    case Isa::kGeneric:
      gemm_reference(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
      return;
  }
}

const char* gemm_kernel_name() { return kernel() == Isa::kGeneric ? "eigen" : isa_name(kernel()); }

}  // namespace m23::kernels
