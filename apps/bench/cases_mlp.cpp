// mlp_train_step: one training step of a post-norm Transformer feed-forward block through the
// tensor library's autodiff, on the decoder's 6304 token rows (8 samples x 4 views x 197 tokens):
//   y = layer_norm(x + linear2(gelu(linear1(x)))), loss = masked_mse(y, target, mask)
// then backward and an SGD update under NoGradGuard. It measures what the allocator is for: after
// the warm-up steps, a step should take its buffers from the cache (os_allocs_per_rep ~ 0) and
// page-fault almost nothing (faults_per_rep). benchmarks/torch_mlp.py is the same step in PyTorch.
#include <cmath>

#include "apps/bench/bench.h"
#include "tensor/autograd.h"
#include "tensor/memory.h"
#include "tensor/ops.h"
#include "tensor/rng.h"

namespace m23::bench {
namespace {

constexpr int64_t kRows = 8 * 4 * 197, kD = 512, kFF = 1024;

Result run_mlp(const Options& opt) {
  Generator gen(0);
  const Tensor x = randn({kRows, kD}, gen), target = randn({kRows, kD}, gen);
  const Tensor mask = gt(rand({kRows, 1}, gen), 0.1f);  // ~10% of the rows are padding
  const float s1 = 1.0f / std::sqrt(static_cast<float>(kD)), s2 = 1.0f / std::sqrt(static_cast<float>(kFF));
  std::vector<Tensor> params = {randn({kFF, kD}, gen) * s1, Tensor::zeros({kFF}), randn({kD, kFF}, gen) * s2,
                                Tensor::zeros({kD}),        Tensor::ones({kD}),   Tensor::zeros({kD})};
  for (Tensor& p : params) p.requires_grad_();
  const Tensor &w1 = params[0], &b1 = params[1], &w2 = params[2], &b2 = params[3], &lw = params[4],
               &lb = params[5];
  auto step = [&] {
    const Tensor h = gelu(linear(x, w1, b1));
    const Tensor y = layer_norm(add(x, linear(h, w2, b2)), lw, lb);
    masked_mse(y, target, mask).backward();
    NoGradGuard ng;
    for (Tensor& p : params) {
      p.add_(p.grad(), -1e-3f);
      p.zero_grad();
    }
  };
  for (int i = 0; i < opt.warmup; ++i) step();
  const uint64_t allocs0 = memory::stats().os_allocs;
  Options timed = opt;
  timed.warmup = 0;
  Result r = time_reps(timed, step);
  const double reps = std::max(1, opt.reps);
  // Matrix FLOPs: 2 forward GEMMs, then dW2, dH, dW1 (x needs no gradient).
  const double gemm = 2.0 * kRows * kD * kFF;
  r.extra["gflops"] = std::round(5.0 * gemm / median(r.ms) / 1e6 * 10.0) / 10.0;
  r.extra["os_allocs_per_rep"] = static_cast<double>(memory::stats().os_allocs - allocs0) / reps;
  r.extra["alloc_peak_mib"] = std::round(memory::stats().peak_in_use / 1048576.0 * 10.0) / 10.0;
  r.extra["alloc_cache"] = memory::caching_enabled();
  return r;
}

[[maybe_unused]] const bool registered = [] {
  static_cast<void>(Registrar("mlp", "mlp_train_step", run_mlp));
  return true;
}();

}  // namespace
}  // namespace m23::bench
