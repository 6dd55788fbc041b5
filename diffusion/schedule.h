#pragma once
// Noise schedules of a discrete Gaussian diffusion (Ho et al. 2020) and the closed forms built on
// them: the forward marginal q(x_t | x_0) and the posterior q(x_{t-1} | x_t, x_0).
//
// Letters: T steps, t in [0, T); beta_t the step variance, alpha_t = 1 - beta_t and
// abar_t = prod_{s <= t} alpha_s. Step t adds noise to x_{t-1} (x_{-1} = x_0), so
//   q(x_t | x_0) = N(sqrt(abar_t) x_0, (1 - abar_t) I).
// Coefficients are kept in double; the kernels that apply them work in float32.
//
// The defaults follow ../shared/SPEC.md §4 (the published Motion-2-to-3 code): T = 100 and
// diffusers' "squaredcos_cap_v2" (Nichol & Dhariwal's cosine schedule): with
//   f(s) = cos^2((s + 0.008) / 1.008 * pi / 2),   beta_t = min(1 - f((t + 1) / T) / f(t / T), 0.999).
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace m23::diffusion {

enum class BetaSchedule { SquaredCosCapV2, Linear };

// "squaredcos_cap_v2" or "linear"; anything else is an error listing both.
BetaSchedule beta_schedule(std::string_view name);
const char* beta_schedule_name(BetaSchedule s);

inline constexpr int kDefaultSteps = 100;                                // SPEC §4 (MDM used 1000)
inline constexpr double kMaxBeta = 0.999;                                // the cap of squaredcos_cap_v2
inline constexpr double kCosineOffset = 0.008;                           // s in f(t) above
inline constexpr double kLinearBetaStart = 1e-4, kLinearBetaEnd = 0.02;  // DDPM's, scaled as MDM by 1000 / T

struct NoiseSchedule {
  BetaSchedule kind = BetaSchedule::SquaredCosCapV2;
  int steps = 0;                   // T
  std::vector<double> betas;       // (T)
  std::vector<double> alpha_bars;  // (T): abar_t

  // abar_{t}, with abar_{-1} = 1 (the clean data), for t in [-1, T).
  double alpha_bar(int64_t t) const;
  // q(x_{t-1} | x_t, x_0) = N(c0 x_0 + ct x_t, var): the "fixed small" variance of DDPM,
  // beta_t (1 - abar_{t-1}) / (1 - abar_t) (0 at t = 0).
  struct Posterior {
    double c0 = 0, ct = 0, var = 0;
  };
  Posterior posterior(int64_t t) const;
  // Throws unless 0 <= t < T, naming `what`.
  void check_step(int64_t t, std::string_view what) const;
};

// T >= 1 steps of the given kind.
NoiseSchedule make_schedule(BetaSchedule kind = BetaSchedule::SquaredCosCapV2, int steps = kDefaultSteps);

}  // namespace m23::diffusion
