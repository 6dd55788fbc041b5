#include "diffusion/schedule.h"

#include <cmath>
#include <numbers>

#include "tensor/error.h"

namespace m23::diffusion {

BetaSchedule beta_schedule(std::string_view name) {
  if (name == "squaredcos_cap_v2") return BetaSchedule::SquaredCosCapV2;
  if (name == "linear") return BetaSchedule::Linear;
  throw Error(fmt::format("unknown beta schedule '{}' (known: squaredcos_cap_v2, linear)", name));
}

const char* beta_schedule_name(BetaSchedule s) {
  return s == BetaSchedule::SquaredCosCapV2 ? "squaredcos_cap_v2" : "linear";
}

NoiseSchedule make_schedule(BetaSchedule kind, int steps) {
  M23_CHECK(steps >= 1 && steps <= 100000, "make_schedule: steps must be in [1, 100000], got {}", steps);
  NoiseSchedule s;
  s.kind = kind;
  s.steps = steps;
  s.betas.resize(static_cast<size_t>(steps));
  const double T = steps;
  if (kind == BetaSchedule::SquaredCosCapV2) {
    auto f = [](double u) {
      const double c = std::cos((u + kCosineOffset) / (1 + kCosineOffset) * std::numbers::pi / 2);
      return c * c;
    };
    for (int t = 0; t < steps; ++t)
      s.betas[static_cast<size_t>(t)] = std::min(1 - f((t + 1) / T) / f(t / T), kMaxBeta);
  } else {
    // DDPM's linear betas for 1000 steps, rescaled so that another T covers the same noise (MDM).
    const double scale = 1000.0 / T, lo = scale * kLinearBetaStart, hi = scale * kLinearBetaEnd;
    for (int t = 0; t < steps; ++t)
      s.betas[static_cast<size_t>(t)] = steps == 1 ? lo : lo + (hi - lo) * t / (T - 1);
  }
  s.alpha_bars.resize(static_cast<size_t>(steps));
  double a = 1;
  for (int t = 0; t < steps; ++t) {
    a *= 1 - s.betas[static_cast<size_t>(t)];
    s.alpha_bars[static_cast<size_t>(t)] = a;
  }
  return s;
}

void NoiseSchedule::check_step(int64_t t, std::string_view what) const {
  M23_CHECK(t >= 0 && t < steps, "{}: diffusion step {} is outside [0, {})", what, t, steps);
}

double NoiseSchedule::alpha_bar(int64_t t) const {
  M23_CHECK(t >= -1 && t < steps, "alpha_bar: step {} is outside [-1, {})", t, steps);
  return t < 0 ? 1.0 : alpha_bars[static_cast<size_t>(t)];
}

NoiseSchedule::Posterior NoiseSchedule::posterior(int64_t t) const {
  check_step(t, "posterior");
  const double ab = alpha_bar(t), ab_prev = alpha_bar(t - 1), beta = betas[static_cast<size_t>(t)];
  Posterior p;
  p.c0 = std::sqrt(ab_prev) * beta / (1 - ab);
  p.ct = std::sqrt(1 - beta) * (1 - ab_prev) / (1 - ab);
  p.var = beta * (1 - ab_prev) / (1 - ab);
  return p;
}

}  // namespace m23::diffusion
