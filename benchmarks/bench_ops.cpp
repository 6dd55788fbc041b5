// Google Benchmark microbenchmarks of the tensor library's ops: every case of the op table
// (tests/op_cases.h), as "<case>/fwd" (inputs without grad: no graph) and "<case>/fwdbwd" (forward,
// then backward from a fixed random output gradient). A case with bench_shapes runs at those (the
// decoder's: 6304 token rows of 512 or 1024 features; attention scores of 32 sequences x 4 heads x
// 197 x 197), in ms; the others at their test shapes, in us (the per-op overhead).
//   build/release/benchmarks/bench_ops --benchmark_counters_tabular=true --benchmark_filter='gelu|softmax'
// bytes_per_second counts the tensors read and written once (the memory-bound floor): forward reads
// the inputs and writes the output; backward reads the output's gradient and the inputs and writes
// the inputs' gradients.
#include <benchmark/benchmark.h>

#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/rng.h"
#include "tests/op_cases.h"

namespace {

using namespace m23;
using m23::testing::OpCase;

int64_t numel(const std::vector<Tensor>& xs) {
  int64_t n = 0;
  for (const Tensor& x : xs) n += x.numel();
  return n;
}

void set_bytes(benchmark::State& st, int64_t floats_moved) {
  st.SetBytesProcessed(static_cast<int64_t>(st.iterations()) * floats_moved * 4);
}

void forward(benchmark::State& st, const OpCase& c) {
  const std::vector<Tensor> xs = m23::testing::make_values(c, c.bench_shapes);
  int64_t out = 0;
  for (auto _ : st) {
    const Tensor y = c.fn(xs);
    out = y.numel();
    benchmark::DoNotOptimize(y.data());
  }
  set_bytes(st, numel(xs) + out);
}

void forward_backward(benchmark::State& st, const OpCase& c) {
  std::vector<Tensor> xs = m23::testing::make_values(c, c.bench_shapes);
  for (size_t i = 0; i < xs.size(); ++i)
    if (c.inputs[i].grad) xs[i].requires_grad_(true);
  Generator gen(1);
  const Tensor g = randn(c.fn(xs).shape(), gen);
  for (auto _ : st) {
    c.fn(xs).backward(g);
    for (Tensor& x : xs) x.zero_grad();
  }
  set_bytes(st, 3 * numel(xs) + 2 * g.numel());
}

}  // namespace

int main(int argc, char** argv) {
  for (const OpCase& c : m23::testing::op_cases()) {
    const benchmark::TimeUnit unit =
        c.bench_shapes.empty() ? benchmark::kMicrosecond : benchmark::kMillisecond;
    benchmark::RegisterBenchmark((c.name + "/fwd").c_str(), [&c](benchmark::State& st) { forward(st, c); })
        ->Unit(unit)
        ->UseRealTime();
    benchmark::RegisterBenchmark((c.name + "/fwdbwd").c_str(),
                                 [&c](benchmark::State& st) { forward_backward(st, c); })
        ->Unit(unit)
        ->UseRealTime();
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
