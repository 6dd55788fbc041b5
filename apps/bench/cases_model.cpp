// Groups "model" and "train": the peer's case_model and case_train (../shared/peer/torch_m23.py)
// on the paper's denoiser (nn/denoiser.h: 8 decoder layers x 512, 4 heads, ff 1024, 44 channels,
// F = 196 frames -> L = 197 tokens, 77 text tokens of 512; dropout 0 as the peer).
//   denoise_step_1x4views_cfg  one sampling step of the multi-view model: 1 sample x 4 views x 2
//                              rows of classifier-free guidance (cond + uncond), forward only
//   train_step_2d_32           one training step of MDM2D on 32 samples: forward, MSE to a fixed
//                              target, backward, clip_grad_norm_(0.5), AdamW (lr 1e-4, wd 1e-2)
//   train_step_mv_8x4views     the same for MDM2DMV on 8 samples x 4 views with the base frozen
//                              (only mv_*, embed_cam and root_process train, SPEC §3)
// Inputs as the peer draws them: t in [0, 100), text lengths 4..19, clip lengths 120..196, random
// cameras. Extras: params (or trainable) counts, as the peer prints.
#include <algorithm>
#include <memory>
#include <vector>

#include "apps/bench/bench.h"
#include "nn/denoiser.h"
#include "nn/optim.h"
#include "tensor/autograd.h"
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
  Options o = opt;
  o.reps = std::max(3, opt.reps / 2);  // as the peer: max(3, reps // 2), one warm-up
  o.warmup = 1;
  Result r = time_reps(o, [&] {
    optim.zero_grad();
    const Tensor out = model.forward(in.x, in.t, in.text, in.text_len, in.length, mv ? in.cam : Tensor());
    mean(square(out - target)).backward();
    nn::clip_grad_norm_(model, 0.5);
    optim.step();
  });
  r.impl = default_impl();
  r.extra["trainable"] = model.num_parameters(true);
  return r;
}

[[maybe_unused]] const bool registered = [] {
  static_cast<void>(Registrar("model", "denoise_step_1x4views_cfg", run_denoise));
  static_cast<void>(
      Registrar("train", "train_step_2d_32", [](const Options& o) { return run_train(o, false); }));
  static_cast<void>(
      Registrar("train", "train_step_mv_8x4views", [](const Options& o) { return run_train(o, true); }));
  return true;
}();

}  // namespace
}  // namespace m23::bench
