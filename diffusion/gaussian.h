#pragma once
// The Gaussian diffusion's kernels on tensors, for a model that predicts x_0 (SPEC §4): noising
// (q_sample), the training loss, one DDPM or DDIM step, and classifier-free guidance. Nothing here
// knows what the data are (2D views, cameras, text): the Motion-2-to-3 pipeline above supplies the
// model, the noise and any hook (apps/ and the m23 pipeline, not diffusion/).
//
// Shapes: x (B, ...) float32, any trailing dims; t (B) diffusion steps in [0, T). Tensors passed in
// are read through contiguous copies where needed; results are new contiguous tensors.
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "diffusion/schedule.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::diffusion {

// x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) noise, with t per sample (B). noise has x0's shape
// (standard normal, or view-consistent "world" noise from the caller). Not differentiable: x_0 is
// data, never a parameter.
Tensor q_sample(const NoiseSchedule& s, const Tensor& x0, std::span<const int64_t> t, const Tensor& noise);

// B steps drawn uniformly from [0, T) (training).
std::vector<int64_t> sample_steps(const NoiseSchedule& s, int64_t batch, Generator& gen);

// The x_0-prediction loss: the mean of (pred - x0)^2 over valid entries, mask broadcast to pred's
// shape (frames, or frames x joints for 2D video data with a confidence mask); differentiable in
// pred. An empty mask means every entry is valid.
Tensor x0_loss(const Tensor& pred, const Tensor& x0, const Tensor& mask = Tensor());

// One ancestral DDPM step t -> t-1 with the posterior mean from the predicted x_0 and the fixed
// small variance: x_{t-1} = c0 x0_pred + ct x_t + sqrt(var_t) z (no noise at t = 0). z has x_t's
// shape and is ignored at t = 0 (may be undefined there).
Tensor ddpm_step(const NoiseSchedule& s, const Tensor& x_t, const Tensor& x0_pred, int64_t t,
                 const Tensor& z);

// One DDIM step t -> t_prev (t_prev < t; -1 = the clean end) (Song et al. 2021, eq. 12):
//   eps = (x_t - sqrt(abar_t) x0) / sqrt(1 - abar_t),
//   sigma = eta sqrt((1 - abar_prev) / (1 - abar_t) (1 - abar_t / abar_prev)),
//   x_prev = sqrt(abar_prev) x0 + sqrt(1 - abar_prev - sigma^2) eps + sigma z.
// eta = 0 is deterministic (z may be undefined); eta = 1 with t_prev = t - 1 is the DDPM step.
Tensor ddim_step(const NoiseSchedule& s, const Tensor& x_t, const Tensor& x0_pred, int64_t t, int64_t t_prev,
                 double eta, const Tensor& z);

// How a sampler that visits `count` < T steps spaces them, exactly as diffusers' schedulers
// (timestep_spacing; steps_offset 0), high to low:
//   Leading:  (arange(count) * (T // count))[::-1]          T = 100, 20: 95, 90, ..., 0
//   Linspace: round(linspace(0, T - 1, count))[::-1]          T = 100, 20: 99, 94, 89, ..., 5, 0
//   Trailing: round(arange(T, 0, -T / count)) - 1             T = 100, 20: 99, 94, ..., 9, 4
// (round = numpy's, half to even). Linspace and Trailing start at t = T - 1, the step the model
// was trained to denoise from pure noise; Leading (the DDIM default of diffusers) skips the
// noisiest T / count - 1 steps. With count = T all three are T-1 ... 0.
enum class TimestepSpacing { Leading, Linspace, Trailing };
TimestepSpacing timestep_spacing(std::string_view name);  // "leading", "linspace" or "trailing"
const char* timestep_spacing_name(TimestepSpacing s);

// The steps a sampler visits, high to low: T-1 ... 0 for count = T (DDPM), else the spacing's.
std::vector<int64_t> sampling_steps(const NoiseSchedule& s, int count, TimestepSpacing spacing);

// Classifier-free guidance on x_0 predictions: uncond + scale (cond - uncond); scale 1 = cond.
Tensor guided(const Tensor& cond, const Tensor& uncond, double scale);

}  // namespace m23::diffusion
