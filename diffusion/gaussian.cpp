#include "diffusion/gaussian.h"

#include <cmath>

#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::diffusion {
namespace {

void check_same(const Tensor& a, const Tensor& b, const char* op, const char* an, const char* bn) {
  M23_CHECK(a.defined() && b.defined(), "{}: {} and {} must be defined", op, an, bn);
  M23_CHECK(a.shape() == b.shape(), "{}: {} {} and {} {} must have the same shape", op, an, a.shape(), bn,
            b.shape());
}

// out = a x + b y (+ c z), elementwise over contiguous float32 data.
Tensor axpby(double a, const Tensor& x, double b, const Tensor& y, double c = 0, const Tensor& z = Tensor()) {
  const Tensor xc = x.contiguous(), yc = y.contiguous();
  const Tensor zc = c != 0 ? z.contiguous() : Tensor();
  Tensor out = Tensor::empty(x.shape());
  const float *px = xc.data(), *py = yc.data(), *pz = c != 0 ? zc.data() : nullptr;
  float* po = out.data();
  const int64_t n = x.numel();
  const float fa = static_cast<float>(a), fb = static_cast<float>(b), fc = static_cast<float>(c);
#pragma omp parallel for schedule(static) if (n > (1 << 16))
  for (int64_t i = 0; i < n; ++i) po[i] = fa * px[i] + fb * py[i] + (pz ? fc * pz[i] : 0.f);
  return out;
}

}  // namespace

Tensor q_sample(const NoiseSchedule& s, const Tensor& x0, std::span<const int64_t> t, const Tensor& noise) {
  check_same(x0, noise, "q_sample", "x0", "noise");
  M23_CHECK(x0.ndim() >= 1 && x0.size(0) == static_cast<int64_t>(t.size()),
            "q_sample: {} steps for a batch of shape {}", t.size(), x0.shape());
  const Tensor xc = x0.contiguous(), nc = noise.contiguous();
  Tensor out = Tensor::empty(x0.shape());
  const int64_t B = x0.size(0), per = B > 0 ? x0.numel() / B : 0;
  for (int64_t b = 0; b < B; ++b) {
    s.check_step(t[static_cast<size_t>(b)], "q_sample");
    const double ab = s.alpha_bar(t[static_cast<size_t>(b)]);
    const float ca = static_cast<float>(std::sqrt(ab)), cn = static_cast<float>(std::sqrt(1 - ab));
    const float *px = xc.data() + b * per, *pn = nc.data() + b * per;
    float* po = out.data() + b * per;
    for (int64_t i = 0; i < per; ++i) po[i] = ca * px[i] + cn * pn[i];
  }
  return out;
}

std::vector<int64_t> sample_steps(const NoiseSchedule& s, int64_t batch, Generator& gen) {
  M23_CHECK(batch >= 0, "sample_steps: batch must be >= 0, got {}", batch);
  const Tensor u = rand({batch}, gen);
  std::vector<int64_t> t(static_cast<size_t>(batch));
  for (int64_t b = 0; b < batch; ++b)
    t[static_cast<size_t>(b)] =
        std::min<int64_t>(s.steps - 1, static_cast<int64_t>(static_cast<double>(u.data()[b]) * s.steps));
  return t;
}

Tensor x0_loss(const Tensor& pred, const Tensor& x0, const Tensor& mask) {
  check_same(pred, x0, "x0_loss", "prediction", "x0");
  return masked_mse(pred, x0, mask);
}

Tensor ddpm_step(const NoiseSchedule& s, const Tensor& x_t, const Tensor& x0_pred, int64_t t,
                 const Tensor& z) {
  check_same(x_t, x0_pred, "ddpm_step", "x_t", "x0 prediction");
  const NoiseSchedule::Posterior p = s.posterior(t);
  if (t == 0) return axpby(p.c0, x0_pred, p.ct, x_t);
  check_same(x_t, z, "ddpm_step", "x_t", "noise");
  return axpby(p.c0, x0_pred, p.ct, x_t, std::sqrt(p.var), z);
}

Tensor ddim_step(const NoiseSchedule& s, const Tensor& x_t, const Tensor& x0_pred, int64_t t, int64_t t_prev,
                 double eta, const Tensor& z) {
  check_same(x_t, x0_pred, "ddim_step", "x_t", "x0 prediction");
  s.check_step(t, "ddim_step");
  M23_CHECK(t_prev >= -1 && t_prev < t, "ddim_step: the previous step {} must be in [-1, {})", t_prev, t);
  M23_CHECK(eta >= 0 && eta <= 1, "ddim_step: eta must be in [0, 1], got {}", eta);
  const double ab = s.alpha_bar(t), ab_prev = s.alpha_bar(t_prev);
  const double sigma = eta * std::sqrt((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev));
  const double c_eps = std::sqrt(std::max(0.0, 1 - ab_prev - sigma * sigma));
  // x_prev = sqrt(abar_prev) x0 + c_eps (x_t - sqrt(abar_t) x0) / sqrt(1 - abar_t) + sigma z
  const double k = c_eps / std::sqrt(1 - ab);
  const double a0 = std::sqrt(ab_prev) - k * std::sqrt(ab);
  if (sigma == 0) return axpby(a0, x0_pred, k, x_t);
  check_same(x_t, z, "ddim_step", "x_t", "noise");
  return axpby(a0, x0_pred, k, x_t, sigma, z);
}

TimestepSpacing timestep_spacing(std::string_view name) {
  if (name == "leading") return TimestepSpacing::Leading;
  if (name == "linspace") return TimestepSpacing::Linspace;
  if (name == "trailing") return TimestepSpacing::Trailing;
  throw Error(fmt::format("unknown timestep spacing '{}' (known: leading, linspace, trailing)", name));
}

const char* timestep_spacing_name(TimestepSpacing s) {
  switch (s) {
    case TimestepSpacing::Leading:
      return "leading";
    case TimestepSpacing::Linspace:
      return "linspace";
    case TimestepSpacing::Trailing:
      return "trailing";
  }
  return "?";
}

std::vector<int64_t> sampling_steps(const NoiseSchedule& s, int count, TimestepSpacing spacing) {
  M23_CHECK(count >= 1 && count <= s.steps, "sampling_steps: {} steps asked of a {}-step schedule", count,
            s.steps);
  const int64_t T = s.steps, n = count;
  // numpy's round: half to even (std::nearbyint in the default rounding mode).
  auto round_even = [](double v) { return static_cast<int64_t>(std::nearbyint(v)); };
  std::vector<int64_t> out;
  out.reserve(static_cast<size_t>(n));
  switch (spacing) {
    case TimestepSpacing::Leading:
      for (int64_t k = n - 1; k >= 0; --k) out.push_back(k * (T / n));
      break;
    case TimestepSpacing::Linspace: {
      // numpy.linspace: start + k * step with step = (stop - start) / (n - 1), the last = stop.
      const double step = n > 1 ? static_cast<double>(T - 1) / static_cast<double>(n - 1) : 0.0;
      for (int64_t k = n - 1; k >= 0; --k)
        out.push_back(k == n - 1 ? T - 1 : round_even(static_cast<double>(k) * step));
      break;
    }
    case TimestepSpacing::Trailing: {
      // numpy.arange(T, 0, -r): T - k r for k < ceil(T / r) = n.
      const double r = static_cast<double>(T) / static_cast<double>(n);
      for (int64_t k = 0; k < n; ++k)
        out.push_back(round_even(static_cast<double>(T) - static_cast<double>(k) * r) - 1);
      break;
    }
  }
  for (size_t i = 1; i < out.size(); ++i)
    M23_CHECK(out[i] < out[i - 1], "sampling_steps: {} spacing of {} steps repeats step {}",
              timestep_spacing_name(spacing), count, out[i]);
  return out;
}

Tensor guided(const Tensor& cond, const Tensor& uncond, double scale) {
  check_same(cond, uncond, "guided", "conditional", "unconditional");
  M23_CHECK(std::isfinite(scale), "guided: the guidance scale must be finite, got {}", scale);
  return axpby(scale, cond, 1 - scale, uncond);
}

}  // namespace m23::diffusion
