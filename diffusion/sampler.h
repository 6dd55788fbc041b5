#pragma once
// The sampling loop of an x_0-predicting diffusion model, DDPM (every step) or DDIM (fewer steps,
// eta), with the hooks the Motion-2-to-3 pipeline needs — without knowing about views or cameras:
//   - the model: x_t, t -> x_0 prediction (classifier-free guidance is the model's business: see
//     guided() in diffusion/gaussian.h);
//   - the noise: a function of the shape (standard normal by default; the multi-view pipeline draws
//     3D "world" noise and projects it into each view, SPEC §4);
//   - an x_0 hook applied to each prediction before the step (identity by default; the MAS
//     consistency block triangulates and re-projects here, SPEC §7);
//   - progress: called after each step.
#include <cstdint>
#include <functional>
#include <string_view>

#include "diffusion/gaussian.h"

namespace m23::diffusion {

enum class SamplerKind { Ddpm, Ddim };
SamplerKind sampler_kind(std::string_view name);  // "ddpm" or "ddim"
const char* sampler_kind_name(SamplerKind k);

// The default is the published sampler (SPEC §4): DDPM over all T = 100 steps, 99 ... 0, fresh
// noise (through hooks.noise: world-consistent for the multi-view model) at every step t > 0.
// DDIM visits `steps` steps spaced by `spacing` (diffusion/gaussian.h; default trailing, which,
// unlike diffusers' leading, starts at t = T - 1) and draws noise at a step only when eta > 0:
// with eta = 0 x_T's noise is the only noise. With eta = 1 and steps = T, DDIM is DDPM.
struct SamplerOptions {
  SamplerKind kind = SamplerKind::Ddpm;
  int steps = 0;                                        // visited steps; 0 = all T (DDPM always visits all T)
  double eta = 0.0;                                     // DDIM's noise scale in [0, 1]
  TimestepSpacing spacing = TimestepSpacing::Trailing;  // DDIM with steps < T
};

using Model = std::function<Tensor(const Tensor& x_t, int64_t t)>;
using NoiseFn = std::function<Tensor(const Shape& shape, Generator& gen)>;
using X0Hook = std::function<Tensor(const Tensor& x0, int64_t t)>;
using ProgressFn = std::function<void(int done, int total)>;

struct SamplerHooks {
  NoiseFn noise;        // empty: randn
  X0Hook x0;            // empty: identity
  ProgressFn progress;  // empty: silent
};

// Draws x_T from the noise and runs the chain down to x_0 (returned). Deterministic for the
// generator's state (the noise draws are the only randomness).
Tensor sample(const NoiseSchedule& s, const Shape& shape, const Model& model, const SamplerOptions& options,
              Generator& gen, const SamplerHooks& hooks = {});

}  // namespace m23::diffusion
