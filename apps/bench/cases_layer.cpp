// Group "layer": the peer's case_layer (../shared/peer/torch_m23.py): one multi-view decoder
// layer (nn::MVTransformerDecoderLayer) on S = 8 samples x V = 4 views x L = 197 tokens, D 512,
// 4 heads, ff 1024, 77 text tokens, dropout 0.
//   mv_layer_fwd     forward under NoGradGuard
//   mv_layer_fwdbwd  forward, loss = sum of the outputs, backward into x and every parameter
//                    (memory needs no gradient), gradients reset every repetition
// The pads are the peer's: per sequence, valid lengths uniform in 120..197 tokens and 4..19 text
// tokens. Every parameter is drawn as torch initialises a fresh layer (mv_linear included: the
// peer's layer does not zero it).
//
// "gflops" counts the matrix FLOPs of the layer as torch computes them (2 m n k per product; the
// cross-attention projects all 77 memory rows even where they are padding):
//   view attention   in-proj 2R*D*3D, out-proj 2R*D*D, scores and values 2 * 2R*V*D, mv_linear 2R*D*D
//   self-attention   in-proj 2R*D*3D, out-proj 2R*D*D, scores and values 2 * 2N*L*L*D
//   cross-attention  q 2R*D*D, k and v 2(N*M)*D*2D, out 2R*D*D, scores and values 2 * 2N*L*M*D
//   FFN              2 * 2R*D*FF
// with R = N*L = 6304 token rows, N = S*V = 32 sequences: 55.7 GFLOP forward. Backward doubles
// every product (gradients of both operands) except the k/v projection of the memory (no input
// gradient): fwdbwd = 3 fwd - 2(N*M)*D*2D = 164.5 GFLOP.
#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>

#include "apps/bench/bench.h"
#include "nn/modules/init.h"
#include "nn/modules/transformer.h"
#include "tensor/autograd.h"
#include "tensor/memory.h"
#include "tensor/ops.h"
#include "tensor/rng.h"

namespace m23::bench {
namespace {

constexpr int64_t kS = 8, kV = 4, kL = 197, kD = 512, kH = 4, kFF = 1024, kM = 77;

struct Flops {
  double fwd = 0, fwdbwd = 0;
};

Flops layer_flops() {
  const double N = kS * kV, R = N * kL, D = kD, L = kL, M = kM, V = kV, FF = kFF;
  const double view = 2 * R * D * 3 * D + 2 * R * D * D + 2 * (2 * R * V * D) + 2 * R * D * D;
  const double self = 2 * R * D * 3 * D + 2 * R * D * D + 2 * (2 * N * L * L * D);
  const double kv = 2 * (N * M) * D * 2 * D;
  const double cross = 2 * R * D * D + kv + 2 * R * D * D + 2 * (2 * N * L * M * D);
  const double ffn = 2 * (2 * R * D * FF);
  Flops f;
  f.fwd = view + self + cross + ffn;
  f.fwdbwd = 3 * f.fwd - kv;
  return f;
}

// Valid-length pads: (n, len) with 1 at positions >= a length drawn uniformly in [lo, hi].
Tensor random_pads(int64_t n, int64_t len, int64_t lo, int64_t hi, Generator& gen) {
  const std::vector<float> u = rand({n}, gen).to_vector();
  std::vector<float> pad(static_cast<size_t>(n * len));
  for (int64_t i = 0; i < n; ++i) {
    const int64_t valid =
        lo + static_cast<int64_t>(u[static_cast<size_t>(i)] * static_cast<float>(hi - lo + 1));
    for (int64_t j = 0; j < len; ++j) pad[static_cast<size_t>(i * len + j)] = j >= valid ? 1.0f : 0.0f;
  }
  return Tensor::from_data({n, len}, pad.data());
}

struct Setup {
  Generator gen{0};
  std::unique_ptr<nn::MVTransformerDecoderLayer> layer;
  Tensor x, mem, tpad, mpad;
  Setup() {
    layer = std::make_unique<nn::MVTransformerDecoderLayer>(nn::DecoderLayerConfig{kD, kH, kFF, 0.0f}, gen);
    Tensor w = layer->parameter("mv_linear.weight"), b = layer->parameter("mv_linear.bias");
    nn::init::linear_default_(w, b, gen);
    x = randn({kS, kV, kL, kD}, gen);
    mem = randn({kS * kV, kM, kD}, gen);
    tpad = random_pads(kS * kV, kL, 120, kL, gen);
    mpad = random_pads(kS * kV, kM, 4, 19, gen);
  }
};

// Adds gflops, and what the caching allocator did per timed repetition (os_allocs_per_rep: blocks
// it had to get from the OS; 0 once the warm-up has filled the cache).
Result finish(Result r, double flops, uint64_t os_allocs_before, int reps) {
  r.extra["gflops"] = std::round(flops / median(r.ms) / 1e6 * 10.0) / 10.0;
  r.extra["os_allocs_per_rep"] =
      static_cast<double>(memory::stats().os_allocs - os_allocs_before) / std::max(1, reps);
  r.extra["alloc_peak_mib"] = std::round(memory::stats().peak_in_use / 1048576.0 * 10.0) / 10.0;
  return r;
}

// time_reps with the warm-up run first, so that os_allocs counts the timed repetitions only.
template <class F>
Result timed(const Options& opt, F&& fn, uint64_t* os_allocs_before) {
  for (int i = 0; i < opt.warmup; ++i) fn();
  *os_allocs_before = memory::stats().os_allocs;
  Options o = opt;
  o.warmup = 0;
  return time_reps(o, fn);
}

Result run_fwd(const Options& opt) {
  Setup s;
  uint64_t allocs = 0;
  Result r = timed(
      opt,
      [&] {
        NoGradGuard ng;
        Tensor y = s.layer->forward(s.x, s.mem, s.tpad, s.mpad);
      },
      &allocs);
  return finish(std::move(r), layer_flops().fwd, allocs, opt.reps);
}

Result run_fwdbwd(const Options& opt) {
  Setup s;
  s.x.requires_grad_();
  uint64_t allocs = 0;
  Result r = timed(
      opt,
      [&] {
        s.x.zero_grad();
        s.layer->zero_grad();
        sum(s.layer->forward(s.x, s.mem, s.tpad, s.mpad)).backward();
      },
      &allocs);
  return finish(std::move(r), layer_flops().fwdbwd, allocs, opt.reps);
}

[[maybe_unused]] const bool registered = [] {
  static_cast<void>(Registrar("layer", "mv_layer_fwd", run_fwd));
  static_cast<void>(Registrar("layer", "mv_layer_fwdbwd", run_fwdbwd));
  return true;
}();

}  // namespace
}  // namespace m23::bench
