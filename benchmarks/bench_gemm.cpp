// GEMM microbenchmarks: the tuned kernel (whatever gemm() dispatches to) against the Eigen
// reference on the peer's three shapes C(m, n) = A(m, k) B(k, n), plus the transposed products of
// training, with a GFLOP/s counter. Threads: m23::num_threads() (M23_THREADS, default all cores).
#include <benchmark/benchmark.h>

#include <cstddef>
#include <random>
#include <vector>

#include "tensor/kernels/gemm.h"
#include "tensor/memory.h"
#include "tensor/threads.h"

namespace {

// A 64-byte aligned fp32 buffer from the caching allocator, filled with normal values.
class Buffer {
 public:
  explicit Buffer(size_t n) : p_(static_cast<float*>(m23::memory::allocate(n * sizeof(float)))), n_(n) {
    std::mt19937 rng(static_cast<unsigned>(n));
    std::normal_distribution<float> nd;
    for (size_t i = 0; i < n; ++i) p_[i] = nd(rng);
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer() { m23::memory::deallocate(p_, n_ * sizeof(float)); }
  float* data() { return p_; }

 private:
  float* p_;
  size_t n_;
};

using GemmFn = void (*)(bool, bool, int64_t, int64_t, int64_t, float, const float*, int64_t, const float*,
                        int64_t, float, float*, int64_t);

// args: m, k, n, trans_a, trans_b.
void run(benchmark::State& state, GemmFn fn) {
  const int64_t m = state.range(0), k = state.range(1), n = state.range(2);
  const bool ta = state.range(3) != 0, tb = state.range(4) != 0;
  Buffer a(static_cast<size_t>(m * k)), b(static_cast<size_t>(k * n)), c(static_cast<size_t>(m * n));
  const int64_t lda = ta ? m : k, ldb = tb ? k : n;
  for (auto _ : state) {
    fn(ta, tb, m, n, k, 1.0f, a.data(), lda, b.data(), ldb, 0.0f, c.data(), n);
    benchmark::ClobberMemory();
  }
  state.counters["GFLOP/s"] =
      benchmark::Counter(2.0 * static_cast<double>(m * n) * static_cast<double>(k),
                         benchmark::Counter::kIsIterationInvariantRate, benchmark::Counter::OneK::kIs1000);
  state.counters["threads"] = m23::num_threads();
  state.SetLabel(fn == &m23::kernels::gemm ? m23::kernels::gemm_kernel_name() : "eigen");
}

void BM_Gemm(benchmark::State& state) { run(state, &m23::kernels::gemm); }
void BM_GemmEigen(benchmark::State& state) { run(state, &m23::kernels::gemm_reference); }

constexpr int64_t kRows = 8 * 4 * 197;

void PeerShapes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"m", "k", "n", "ta", "tb"});
  b->Args({kRows, 512, 1536, 0, 0})->Args({kRows, 512, 1024, 0, 0})->Args({kRows, 1024, 512, 0, 0});
}

void TrainingShapes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"m", "k", "n", "ta", "tb"});
  b->Args({kRows, 512, 1536, 0, 1})->Args({kRows, 1536, 512, 0, 0})->Args({1536, kRows, 512, 1, 0});
  b->Args({512, kRows, 512, 1, 0})->Args({256, 256, 256, 0, 0})->Args({64, 64, 64, 0, 0});
}

BENCHMARK(BM_Gemm)->Apply(PeerShapes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GemmEigen)->Apply(PeerShapes)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Gemm)->Apply(TrainingShapes)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
