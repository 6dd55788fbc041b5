// Google Benchmark microbenchmarks of the tensor library's non-GEMM ops on the decoder's shapes
// (6304 token rows of 512 or 1024 features; attention scores of 32 sequences x 4 heads x 197 x 197).
//   build/release/benchmarks/bench_ops --benchmark_counters_tabular=true
// bytes_per_second counts the tensors read and written once (the memory-bound floor).
#include <benchmark/benchmark.h>

#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/rng.h"

namespace {

using namespace m23;

constexpr int64_t kRows = 8 * 4 * 197;

Tensor input(const Shape& s, bool grad = false) {
  Generator g(1);
  Tensor t = randn(s, g);
  if (grad) t.requires_grad_();
  return t;
}

void set_bytes(benchmark::State& st, int64_t floats_moved) {
  st.SetBytesProcessed(static_cast<int64_t>(st.iterations()) * floats_moved * 4);
}

void BM_gelu_fwd(benchmark::State& st) {
  const Tensor x = input({kRows, 1024});
  for (auto _ : st) benchmark::DoNotOptimize(gelu(x).data());
  set_bytes(st, 2 * x.numel());
}

void BM_gelu_fwdbwd(benchmark::State& st) {
  Tensor x = input({kRows, 1024}, true);
  const Tensor g = input({kRows, 1024});
  for (auto _ : st) {
    gelu(x).backward(g);
    x.zero_grad();
  }
  set_bytes(st, 5 * x.numel());
}

void BM_add_bias(benchmark::State& st) {
  const Tensor x = input({kRows, 512}), b = input({512});
  for (auto _ : st) benchmark::DoNotOptimize(add(x, b).data());
  set_bytes(st, 2 * x.numel());
}

void BM_softmax_scores(benchmark::State& st) {
  const Tensor s = input({32 * 4, 197, 197});
  for (auto _ : st) benchmark::DoNotOptimize(softmax(s, -1).data());
  set_bytes(st, 2 * s.numel());
}

void BM_layer_norm_fwd(benchmark::State& st) {
  const Tensor x = input({kRows, 512}), w = input({512}), b = input({512});
  for (auto _ : st) benchmark::DoNotOptimize(layer_norm(x, w, b).data());
  set_bytes(st, 2 * x.numel());
}

void BM_layer_norm_fwdbwd(benchmark::State& st) {
  Tensor x = input({kRows, 512}, true), w = input({512}, true), b = input({512}, true);
  const Tensor g = input({kRows, 512});
  for (auto _ : st) {
    layer_norm(x, w, b).backward(g);
    x.zero_grad();
    w.zero_grad();
    b.zero_grad();
  }
  set_bytes(st, 5 * x.numel());
}

void BM_sum_rows(benchmark::State& st) {  // bias gradient: (6304, 512) -> (512)
  const Tensor x = input({kRows, 512});
  for (auto _ : st) benchmark::DoNotOptimize(sum(x, {0}).data());
  set_bytes(st, x.numel());
}

void BM_transpose_copy(benchmark::State& st) {  // (L, N, D) -> (N, L, D) contiguous
  const Tensor x = input({197, 32, 512});
  for (auto _ : st) benchmark::DoNotOptimize(x.permute({1, 0, 2}).contiguous().data());
  set_bytes(st, 2 * x.numel());
}

BENCHMARK(BM_gelu_fwd)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_gelu_fwdbwd)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_add_bias)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_softmax_scores)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_layer_norm_fwd)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_layer_norm_fwdbwd)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_sum_rows)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_transpose_copy)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
