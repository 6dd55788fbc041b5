// Groups "model" and "train": the peer's case_model and case_train (../shared/peer/torch_m23.py)
// on the paper's denoiser (nn/denoiser.h: 8 decoder layers x 512, 4 heads, ff 1024, 44 channels,
// F = 196 frames -> L = 197 tokens, 77 text tokens of 512; dropout 0 as the peer).
//   denoise_step_1x4views_cfg  one sampling step of the multi-view model: 1 sample x 4 views x 2
//                              rows of classifier-free guidance (cond + uncond), forward only
//   train_step_2d_32           one training step of MDM2D on 32 samples: forward, MSE to a fixed
//                              target, backward, clip_grad_norm_(0.5), AdamW (lr 1e-4, wd 1e-2)
//   train_step_mv_8x4views     the same for MDM2DMV on 8 samples x 4 views with the base frozen
//                              (only mv_*, embed_cam and root_process train, SPEC §3)
//   sample_100steps_4views_196f_paper  (m23 only) one whole guided sample of the multi-view model:
//                              diffusion::sample (DDPM, T = 100, squaredcos_cap_v2) over 1 sample x
//                              4 views x 196 frames, each of the 100 steps one no-grad forward of
//                              the 2 guidance rows (cond with the peer's text, uncond with no text
//                              tokens, as pipeline/sample.cpp builds them) plus guided() and the step
// Inputs as the peer draws them: t in [0, 100), text lengths 4..19, clip lengths 120..196, random
// cameras. Extras: params (or trainable) counts, as the peer prints; the training cases add the
// caching allocator's figures of one instrumented step (the first, which is also the warm-up):
// saved_mib (bytes in use after the forward minus before: what the graph keeps for backward),
// alloc_peak_mib (the allocator's high-water mark over that step and the timed ones) and
// cached_mib (free blocks the cache holds at the end).
//
// The peer's dropout: its MVDecoderLayer is its own module (not nn.TransformerDecoderLayer) with
// nn.MultiheadAttention(dropout=0.0) and no nn.Dropout anywhere, so .train() drops nothing; m23's
// cases set dropout 0 to do the same work.
#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "apps/bench/bench.h"
#include "diffusion/gaussian.h"
#include "diffusion/sampler.h"
#include "diffusion/schedule.h"
#include "nn/models/denoiser.h"
#include "nn/modules/optim.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/memory.h"
#include "tensor/ops.h"
#include "tensor/rng.h"

namespace m23::bench {
namespace {

constexpr int64_t kF = 196, kM = 77, kText = 512;

struct Inputs {
  Tensor x, text, cam;
  std::vector<int64_t> t, text_len, length;
};

std::vector<int64_t> uniform_ints(int64_t n, int64_t lo, int64_t hi, Generator& gen) {
  const std::vector<float> u = rand({n}, gen).to_vector();
  std::vector<int64_t> out(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i)
    out[static_cast<size_t>(i)] =
        std::min(hi, lo + static_cast<int64_t>(u[static_cast<size_t>(i)] * static_cast<float>(hi - lo + 1)));
  return out;
}

Inputs inputs(int64_t S, int64_t V, Generator& gen) {
  Inputs in;
  in.x = randn({S, V, 44, kF}, gen);
  in.t = uniform_ints(S, 0, 99, gen);
  in.text = randn({S, kM, kText}, gen);
  in.text_len = uniform_ints(S, 4, 19, gen);
  in.length = uniform_ints(S, 120, kF, gen);
  in.cam = randn({S, V, 5}, gen);
  return in;
}

double mib(size_t bytes) { return std::round(static_cast<double>(bytes) / 1048576.0 * 10.0) / 10.0; }

nn::DenoiserConfig paper(bool mv) {
  nn::DenoiserConfig c = nn::DenoiserConfig::preset("paper", mv);
  c.dropout = 0;
  return c;
}

Result run_denoise(const Options& opt) {
  Generator gen(0);
  nn::Denoiser model(paper(true), gen);
  model.eval();
  const Inputs in = inputs(2, 4, gen);  // the cond and uncond rows of one guided sample
  Result r = time_reps(opt, [&] {
    NoGradGuard ng;
    Tensor y = model.forward(in.x, in.t, in.text, in.text_len, in.length, in.cam);
  });
  r.impl = default_impl();
  r.extra["params"] = model.num_parameters();
  return r;
}

Result run_train(const Options& opt, bool mv) {
  Generator gen(0);
  nn::Denoiser model(paper(mv), gen);
  model.train();
  if (mv) model.freeze_base();
  const int64_t S = mv ? 8 : 32, V = mv ? 4 : 1;
  const Inputs in = inputs(S, V, gen);
  const Tensor target = randn(in.x.shape(), gen);
  nn::AdamW optim(model.named_trainable_parameters(), {.lr = 1e-4, .weight_decay = 1e-2});
  auto forward = [&] {
    return model.forward(in.x, in.t, in.text, in.text_len, in.length, mv ? in.cam : Tensor());
  };
  auto finish = [&](const Tensor& out) {
    mean(square(out - target)).backward();
    nn::clip_grad_norm_(model, 0.5);
    optim.step();
  };
  // The warm-up step (the peer runs one), instrumented: what the graph keeps for backward.
  memory::reset_peak();
  optim.zero_grad();
  const size_t before = memory::stats().in_use;
  size_t saved = 0;
  {
    const Tensor out = forward();
    saved = memory::stats().in_use - before;
    finish(out);
  }
  Options o = opt;
  o.reps = std::max(3, opt.reps / 2);  // as the peer: max(3, reps // 2), one warm-up (above)
  o.warmup = 0;
  const uint64_t os_allocs0 = memory::stats().os_allocs;
  Result r = time_reps(o, [&] {
    optim.zero_grad();
    finish(forward());
  });
  const memory::Stats ms = memory::stats();
  r.extra["os_allocs_per_rep"] = static_cast<double>(ms.os_allocs - os_allocs0) / o.reps;
  r.impl = default_impl();
  r.extra["trainable"] = model.num_parameters(true);
  r.extra["saved_mib"] = mib(saved);
  r.extra["alloc_peak_mib"] = mib(ms.peak_in_use);
  r.extra["cached_mib"] = mib(ms.cached);
  return r;
}

// One whole sample as pipeline/sample.cpp runs it, without text encoder or geometry: the model
// sees the 2 guidance rows (the peer's text for the conditional one, no tokens for the other).
Result run_sample(const Options& opt) {
  Generator gen(0);
  nn::Denoiser model(paper(true), gen);
  model.eval();
  const Inputs in = inputs(1, 4, gen);
  const Tensor text = concat({in.text, Tensor::zeros(in.text.shape())}, 0);
  const std::vector<int64_t> text_len = {in.text_len[0], 0}, length = {kF, kF};
  const Tensor cam = concat({in.cam, in.cam}, 0);
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  const diffusion::Model denoise = [&](const Tensor& x, int64_t t) {
    NoGradGuard ng;
    const std::vector<int64_t> steps = {t, t};
    const Tensor out = model.forward(concat({x, x}, 0), steps, text, text_len, length, cam);
    return diffusion::guided(out.slice(0, 0, 1).contiguous(), out.slice(0, 1, 2).contiguous(),
                             2.5);  // any scale != 1
  };
  Options o = opt;
  o.reps = std::min(opt.reps, 2);  // a sample is 100 forwards: one or two reps
  o.warmup = 0;
  Generator noise(1);
  Result r = time_reps(o, [&] {
    const Tensor x0 = diffusion::sample(schedule, {1, 4, 44, kF}, denoise, {}, noise);
    M23_CHECK(x0.shape() == Shape({1, 4, 44, kF}), "sample: output {}", x0.shape());
  });
  r.impl = default_impl();
  r.extra["steps"] = schedule.steps;
  r.extra["s_med"] = std::round(median(r.ms) / 10.0) / 100.0;
  return r;
}

[[maybe_unused]] const bool registered = [] {
  static_cast<void>(Registrar("model", "denoise_step_1x4views_cfg", run_denoise));
  static_cast<void>(
      Registrar("train", "train_step_2d_32", [](const Options& o) { return run_train(o, false); }));
  static_cast<void>(
      Registrar("train", "train_step_mv_8x4views", [](const Options& o) { return run_train(o, true); }));
  static_cast<void>(Registrar("sample", "sample_100steps_4views_196f_paper", run_sample));
  return true;
}();

}  // namespace
}  // namespace m23::bench
