#include "diffusion/sampler.h"

#include "tensor/error.h"

namespace m23::diffusion {

SamplerKind sampler_kind(std::string_view name) {
  if (name == "ddpm") return SamplerKind::Ddpm;
  if (name == "ddim") return SamplerKind::Ddim;
  throw Error(fmt::format("unknown sampler '{}' (known: ddpm, ddim)", name));
}

const char* sampler_kind_name(SamplerKind k) { return k == SamplerKind::Ddpm ? "ddpm" : "ddim"; }

Tensor sample(const NoiseSchedule& s, const Shape& shape, const Model& model, const SamplerOptions& options,
              Generator& gen, const SamplerHooks& hooks) {
  M23_CHECK(model != nullptr, "sample: no model");
  const bool ddpm = options.kind == SamplerKind::Ddpm;
  M23_CHECK(!ddpm || options.steps == 0 || options.steps == s.steps,
            "sample: DDPM visits all {} steps (asked for {}); use DDIM for fewer", s.steps, options.steps);
  const std::vector<int64_t> steps =
      sampling_steps(s, options.steps == 0 ? s.steps : options.steps, options.spacing);
  auto noise = [&](const Shape& sh) { return hooks.noise ? hooks.noise(sh, gen) : randn(sh, gen); };
  Tensor x = noise(shape);
  M23_CHECK(x.shape() == shape, "sample: the noise function gave {} for shape {}", x.shape(), shape);
  const int total = static_cast<int>(steps.size());
  for (int i = 0; i < total; ++i) {
    const int64_t t = steps[static_cast<size_t>(i)];
    const int64_t t_prev = i + 1 < total ? steps[static_cast<size_t>(i + 1)] : -1;
    Tensor x0 = model(x, t);
    M23_CHECK(x0.shape() == shape, "sample: the model returned {} for x_t of shape {} at step {}", x0.shape(),
              shape, t);
    if (hooks.x0) x0 = hooks.x0(x0, t);
    // Noise is drawn only where the step uses it, so DDIM with eta = 0 draws none after x_T.
    const bool noisy = ddpm ? t > 0 : (options.eta > 0 && t_prev >= 0);
    const Tensor z = noisy ? noise(shape) : Tensor();
    x = ddpm ? ddpm_step(s, x, x0, t, z) : ddim_step(s, x, x0, t, t_prev, options.eta, z);
    if (hooks.progress) hooks.progress(i + 1, total);
  }
  return x;
}

}  // namespace m23::diffusion
