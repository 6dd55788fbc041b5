// Group "attn": the peer's case_attn (../shared/peer/torch_m23.py), on the fused kernels of
// nn/attention.h and nn/view_attention.h. N = S*V = 32 sequences of L = 197 tokens, D 512, 4 heads.
//   self_attn_*   self-attention with a key-padding mask from valid lengths uniform in 120..197
//   cross_attn_*  cross-attention to a (32, 77, 512) memory, mask from text lengths 4..19
//   view_attn_*   attention across the V = 4 views of each of L*S = 1576 tokens: the peer's
//                 xv (V, L*S, D), which in m23's (B, V, L, D) layout is (1, 4, 1576, 512); no mask
//   *_fwd     forward under NoGradGuard
//   *_fwdbwd  forward, loss = sum of the outputs, backward into the inputs (x; memory for cross)
//             and all four parameters, gradients reset every repetition
//
// "gflops" counts the case's matrix FLOPs as torch computes them (2 m n k per product, every key
// included even where it is padding), R = N*L = 6304 token rows, M = 77 memory tokens:
//   self   in-proj 2R*D*3D + out-proj 2R*D*D + scores and values 2 * 2N*L*L*D        = 15.76 GFLOP
//   cross  q 2R*D*D + k,v 2(N*M)*D*2D + out 2R*D*D + scores and values 2 * 2N*L*M*D  = 10.18 GFLOP
//   view   in-proj 2R*D*3D + out-proj 2R*D*D + scores and values 2 * 2R*V*D          = 13.26 GFLOP
// and fwdbwd = 3 x fwd (backward computes both operands' gradients of every product).
// m23 skips the masked keys (their probabilities are 0: no score, no value, no k/v projection of
// masked memory rows), so it executes fewer FLOPs than that; "gflops_exec" is the rate on the
// FLOPs it actually executes.
#include <cmath>

#include "apps/bench/bench.h"
#include "nn/kernels/attention.h"
#include "nn/kernels/view_attention.h"
#include "nn/modules/init.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/rng.h"

namespace m23::bench {
namespace {

constexpr int64_t kS = 8, kV = 4, kL = 197, kD = 512, kH = 4, kM = 77, kN = kS * kV;

// (n, len) key-padding mask: 1 at positions >= a valid length drawn uniformly in [lo, hi].
// Also returns the valid lengths.
Tensor random_pads(int64_t n, int64_t len, int64_t lo, int64_t hi, Generator& gen,
                   std::vector<int64_t>& valid) {
  const std::vector<float> u = rand({n}, gen).to_vector();
  Tensor pad = Tensor::zeros({n, len});
  valid.assign(static_cast<size_t>(n), 0);
  for (int64_t i = 0; i < n; ++i) {
    const int64_t v =
        std::min(hi, lo + static_cast<int64_t>(u[static_cast<size_t>(i)] * static_cast<float>(hi - lo + 1)));
    valid[static_cast<size_t>(i)] = v;
    for (int64_t j = v; j < len; ++j) pad.set({i, j}, 1.0f);
  }
  return pad;
}

// nn.MultiheadAttention's initialisation: in_proj xavier, out_proj as a Linear, biases 0.
std::vector<Tensor> mha_params(Generator& gen) {
  Tensor w_in = Tensor::empty({3 * kD, kD}), b_in = Tensor::zeros({3 * kD});
  Tensor w_out = Tensor::empty({kD, kD}), b_out = Tensor::zeros({kD});
  nn::init::xavier_uniform_(w_in, gen);
  Tensor no_bias;
  nn::init::linear_default_(w_out, no_bias, gen);
  return {w_in, b_in, w_out, b_out};
}

double round1(double v) { return std::round(v * 10.0) / 10.0; }

// Times fn (which returns the output) as *_fwd (no grad) or *_fwdbwd (sum backward into `leaves`).
Result time_case(const Options& opt, bool backward, std::vector<Tensor>& leaves,
                 const std::function<Tensor()>& fn, double flops_fwd, double exec_fwd) {
  Result r;
  if (backward) {
    for (Tensor& t : leaves) t.requires_grad_(true);
    r = time_reps(opt, [&] {
      for (Tensor& t : leaves) t.zero_grad();
      sum(fn()).backward();
    });
    for (Tensor& t : leaves) t.zero_grad();
  } else {
    NoGradGuard ng;
    r = time_reps(opt, [&] { static_cast<void>(fn()); });
  }
  const double mult = backward ? 3.0 : 1.0, ms = median(r.ms);
  r.extra["gflops"] = round1(mult * flops_fwd / ms / 1e6);
  r.extra["gflops_exec"] = round1(mult * exec_fwd / ms / 1e6);
  return r;
}

Result run_self(const Options& opt, bool backward) {
  Generator gen(0);
  std::vector<int64_t> valid;
  const Tensor pad = random_pads(kN, kL, 120, kL, gen, valid);
  std::vector<Tensor> leaves = {randn({kN, kL, kD}, gen)};
  for (const Tensor& p : mha_params(gen)) leaves.push_back(p);
  const double R = kN * kL, D = kD;
  double keys = 0;
  for (int64_t v : valid) keys += static_cast<double>(v);
  const double proj = 2 * R * D * 3 * D + 2 * R * D * D;
  const double flops = proj + 2 * (2.0 * kN * kL * kL * D), exec = proj + 2 * (2.0 * kL * keys * D);
  const std::vector<Tensor>& l = leaves;
  return time_case(
      opt, backward, leaves,
      [&] { return nn::multihead_attention(l[0], l[0], l[1], l[2], l[3], l[4], kH, pad); }, flops, exec);
}

Result run_cross(const Options& opt, bool backward) {
  Generator gen(1);
  std::vector<int64_t> valid;
  const Tensor x = randn({kN, kL, kD}, gen), mem = randn({kN, kM, kD}, gen);
  const Tensor pad = random_pads(kN, kM, 4, 19, gen, valid);
  std::vector<Tensor> leaves = {x, mem};
  for (const Tensor& p : mha_params(gen)) leaves.push_back(p);
  const double R = kN * kL, D = kD;
  double keys = 0;
  for (int64_t v : valid) keys += static_cast<double>(v);
  const double qo = 2 * (2 * R * D * D);
  const double flops = qo + 2.0 * (kN * kM) * D * 2 * D + 2 * (2.0 * kN * kL * kM * D);
  const double exec = qo + 2.0 * keys * D * 2 * D + 2 * (2.0 * kL * keys * D);
  const std::vector<Tensor>& l = leaves;
  return time_case(
      opt, backward, leaves,
      [&] { return nn::multihead_attention(l[0], l[1], l[2], l[3], l[4], l[5], kH, pad); }, flops, exec);
}

Result run_view(const Options& opt, bool backward) {
  Generator gen(2);
  std::vector<Tensor> leaves = {randn({1, kV, kL * kS, kD}, gen)};
  for (const Tensor& p : mha_params(gen)) leaves.push_back(p);
  const double R = kN * kL, D = kD;
  const double flops = 2 * R * D * 3 * D + 2 * R * D * D + 2 * (2 * R * kV * D);
  const std::vector<Tensor>& l = leaves;
  return time_case(
      opt, backward, leaves, [&] { return nn::view_attention(l[0], l[1], l[2], l[3], l[4], kH); }, flops,
      flops);
}

[[maybe_unused]] const bool registered = [] {
  static_cast<void>(Registrar("attn", "self_attn_fwd", [](const Options& o) { return run_self(o, false); }));
  static_cast<void>(
      Registrar("attn", "self_attn_fwdbwd", [](const Options& o) { return run_self(o, true); }));
  static_cast<void>(
      Registrar("attn", "cross_attn_fwd", [](const Options& o) { return run_cross(o, false); }));
  static_cast<void>(
      Registrar("attn", "cross_attn_fwdbwd", [](const Options& o) { return run_cross(o, true); }));
  static_cast<void>(Registrar("attn", "view_attn_fwd", [](const Options& o) { return run_view(o, false); }));
  static_cast<void>(
      Registrar("attn", "view_attn_fwdbwd", [](const Options& o) { return run_view(o, true); }));
  return true;
}();

}  // namespace
}  // namespace m23::bench
