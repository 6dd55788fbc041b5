// diffusion/: the schedule against its closed form, the posterior against Gaussian conditioning
// done the long way, q_sample's statistics, DDPM and DDIM chains that must reproduce known data
// distributions with an exact x_0 predictor, guidance, the sampler's hooks and its errors.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "diffusion/gaussian.h"
#include "diffusion/sampler.h"
#include "diffusion/schedule.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::diffusion;
using m23::testing::error_of;

namespace {

double f_cos(double u) {
  const double c = std::cos((u + 0.008) / 1.008 * std::numbers::pi / 2);
  return c * c;
}

struct Moments {
  double mean = 0, std = 0;
};
Moments moments(const Tensor& x) {
  const auto v = x.to_vector();
  double s = 0, q = 0;
  for (float e : v) s += e;
  const double m = s / static_cast<double>(v.size());
  for (float e : v) q += (e - m) * (e - m);
  return {m, std::sqrt(q / static_cast<double>(v.size()))};
}

// The exact x_0 predictor for data x_0 ~ N(m, sd^2) elementwise: E[x_0 | x_t].
Model gaussian_oracle(const NoiseSchedule& s, double m, double sd) {
  return [&s, m, sd](const Tensor& x, int64_t t) {
    const double ab = s.alpha_bar(t), v = sd * sd;
    const double gain = v * std::sqrt(ab) / (ab * v + 1 - ab);
    return (x - static_cast<float>(std::sqrt(ab) * m)) * static_cast<float>(gain) + static_cast<float>(m);
  };
}

}  // namespace

TEST_CASE("squaredcos_cap_v2: abar_t telescopes to f((t+1)/T) / f(0) below the cap; the cap at the end") {
  for (int T : {10, 100, 1000}) {
    const NoiseSchedule s = make_schedule(BetaSchedule::SquaredCosCapV2, T);
    REQUIRE(s.betas.size() == static_cast<size_t>(T));
    for (int t = 0; t < T - 1; ++t) {
      INFO("T ", T, " t ", t);
      CHECK(s.alpha_bars[static_cast<size_t>(t)] ==
            doctest::Approx(f_cos((t + 1.0) / T) / f_cos(0)).epsilon(1e-9));
      CHECK(s.betas[static_cast<size_t>(t)] < 0.999);
    }
    CHECK(s.betas.back() == 0.999);  // f(1) = cos^2(pi/2) = 0: the last beta is capped
    for (int t = 1; t < T; ++t) CHECK(s.betas[static_cast<size_t>(t)] >= s.betas[static_cast<size_t>(t - 1)]);
  }
  const NoiseSchedule s = make_schedule();
  CHECK(s.steps == 100);
  CHECK(s.betas[0] == doctest::Approx(1 - f_cos(0.01) / f_cos(0)));
  CHECK(s.alpha_bar(-1) == 1.0);
  // Linear, DDPM's 1e-4 .. 0.02 for T = 1000.
  const NoiseSchedule l = make_schedule(BetaSchedule::Linear, 1000);
  CHECK(l.betas.front() == doctest::Approx(1e-4));
  CHECK(l.betas.back() == doctest::Approx(0.02));
  CHECK(beta_schedule("linear") == BetaSchedule::Linear);
  CHECK(error_of([] { (void)beta_schedule("cosine"); }).find("squaredcos_cap_v2") != std::string::npos);
  CHECK(error_of([] { (void)make_schedule(BetaSchedule::Linear, 0); }).find("steps") != std::string::npos);
}

TEST_CASE("posterior q(x_{t-1} | x_t, x_0) equals Gaussian conditioning of the joint (x_{t-1}, x_t)") {
  const NoiseSchedule s = make_schedule();
  for (int64_t t : {0, 1, 17, 50, 98, 99}) {
    const double abp = s.alpha_bar(t - 1), beta = s.betas[static_cast<size_t>(t)], a = 1 - beta;
    // x_{t-1} = sqrt(abp) x0 + sqrt(1 - abp) e1,  x_t = sqrt(a) x_{t-1} + sqrt(beta) e2
    const double s11 = 1 - abp, s12 = std::sqrt(a) * (1 - abp), s22 = a * (1 - abp) + beta;
    const double ct = s12 / s22, c0 = std::sqrt(abp) - ct * std::sqrt(a * abp), var = s11 - s12 * s12 / s22;
    const auto p = s.posterior(t);
    INFO("t ", t);
    CHECK(p.ct == doctest::Approx(ct).epsilon(1e-12));
    CHECK(p.c0 == doctest::Approx(c0).epsilon(1e-12));
    CHECK(p.var == doctest::Approx(var).epsilon(1e-10));
    CHECK(s22 == doctest::Approx(1 - s.alpha_bar(t)).epsilon(1e-12));
  }
  CHECK(s.posterior(0).c0 == doctest::Approx(1.0));  // the last step returns the prediction
  CHECK(s.posterior(0).var == 0.0);
}

TEST_CASE("q_sample: per-sample coefficients and the marginal's moments") {
  const NoiseSchedule s = make_schedule();
  Generator gen(3);
  const int64_t n = 40000;
  const Tensor x0 = Tensor::full({3, n}, 2.0f), noise = randn({3, n}, gen);
  const std::vector<int64_t> t = {0, 40, 99};
  const Tensor xt = q_sample(s, x0, t, noise);
  for (int64_t b = 0; b < 3; ++b) {
    const double ab = s.alpha_bar(t[static_cast<size_t>(b)]);
    const Moments m = moments(xt.select(0, b).contiguous());
    INFO("t ", t[static_cast<size_t>(b)]);
    CHECK(m.mean == doctest::Approx(2 * std::sqrt(ab)).epsilon(0.02).scale(1));
    CHECK(m.std == doctest::Approx(std::sqrt(1 - ab)).epsilon(0.02).scale(1));
    CHECK(xt.at({b, 7}) ==
          doctest::Approx(std::sqrt(ab) * 2 + std::sqrt(1 - ab) * noise.at({b, 7})).epsilon(1e-6));
  }
  // Steps drawn for training are in range and cover it.
  const std::vector<int64_t> steps = sample_steps(s, 5000, gen);
  std::vector<int> seen(100, 0);
  for (int64_t v : steps) {
    REQUIRE(v >= 0);
    REQUIRE(v < 100);
    seen[static_cast<size_t>(v)]++;
  }
  for (int c : seen) CHECK(c > 20);
  CHECK(error_of([&] {
          (void)q_sample(s, x0, std::vector<int64_t>{0, 1, 100}, noise);
        }).find("100") != std::string::npos);
  CHECK(error_of([&] {
          (void)q_sample(s, x0, std::vector<int64_t>{0, 1}, noise);
        }).find("steps") != std::string::npos);
}

TEST_CASE("DDPM and DDIM chains with the exact x_0 predictor reproduce Gaussian data") {
  const NoiseSchedule s = make_schedule();
  const double m = 1.5, sd = 0.4;
  const Model oracle = gaussian_oracle(s, m, sd);
  const Shape shape{20000};
  struct Case {
    SamplerOptions opt;
    double tol;
  };
  for (const Case& c :
       {Case{{SamplerKind::Ddpm, 0, 0}, 0.03}, Case{{SamplerKind::Ddim, 50, 0}, 0.03},
        Case{{SamplerKind::Ddim, 20, 1.0}, 0.03}, Case{{SamplerKind::Ddim, 100, 0.5}, 0.03}}) {
    Generator gen(11);
    int calls = 0;
    SamplerHooks hooks;
    hooks.progress = [&](int done, int total) {
      ++calls;
      CHECK(done <= total);
    };
    const Tensor x = sample(s, shape, oracle, c.opt, gen, hooks);
    const Moments mo = moments(x);
    INFO(std::string(sampler_kind_name(c.opt.kind)), " steps ", c.opt.steps, " eta ", c.opt.eta, ": mean ",
         mo.mean, " std ", mo.std);
    // Near the data distribution (a plug-in mean loses some spread over coarse steps) ...
    CHECK(std::abs(mo.mean - m) < 0.02);
    CHECK(std::abs(mo.std - sd) < 0.2 * sd);
    // ... and exactly what the linear-Gaussian chain gives: x_prev = A x + b + sigma z, so the mean
    // and variance follow in closed form, step by step (eq. 12 of Song et al., written out here).
    double mean = 0, var = 1;
    const auto steps = sampling_steps(s, c.opt.steps == 0 ? 100 : c.opt.steps, c.opt.spacing);
    for (size_t i = 0; i < steps.size(); ++i) {
      const int64_t t = steps[i], tp = i + 1 < steps.size() ? steps[i + 1] : -1;
      const double ab = s.alpha_bar(t), abp = s.alpha_bar(tp), v = sd * sd;
      const double g = v * std::sqrt(ab) / (ab * v + 1 - ab);  // x0_hat = m + g (x - sqrt(ab) m)
      double cx0, cx, sig;
      if (c.opt.kind == SamplerKind::Ddpm) {
        const auto p = s.posterior(t);
        cx0 = p.c0, cx = p.ct, sig = std::sqrt(p.var);
      } else {
        sig = c.opt.eta * std::sqrt((1 - abp) / (1 - ab) * (1 - ab / abp));
        const double ce = std::sqrt(1 - abp - sig * sig) / std::sqrt(1 - ab);
        cx0 = std::sqrt(abp) - ce * std::sqrt(ab), cx = ce;
      }
      const double A = cx0 * g + cx, b = cx0 * (m - g * std::sqrt(ab) * m);
      mean = A * mean + b;
      var = A * A * var + sig * sig;
    }
    const double n = static_cast<double>(shape[0]);
    CHECK(std::abs(mo.mean - mean) < 4 * std::sqrt(var / n));
    CHECK(std::abs(mo.std - std::sqrt(var)) < 4 * std::sqrt(var / (2 * n)) + 1e-4);
    CHECK(calls == (c.opt.steps == 0 ? 100 : c.opt.steps));
  }
  // A data set of one point: the chain ends exactly on it.
  const Model point = [](const Tensor& x, int64_t) { return Tensor::full(x.shape(), 0.25f); };
  for (SamplerKind k : {SamplerKind::Ddpm, SamplerKind::Ddim}) {
    Generator gen(2);
    const Tensor x = sample(s, {64}, point, {k, k == SamplerKind::Ddim ? 10 : 0, 0.3}, gen);
    for (float v : x.to_vector()) CHECK(v == doctest::Approx(0.25).epsilon(1e-6));
  }
}

TEST_CASE("DDIM with eta = 1 over consecutive steps is the DDPM step; eta = 0 is deterministic") {
  const NoiseSchedule s = make_schedule();
  Generator gen(5);
  const Tensor xt = randn({2, 44, 30}, gen), x0 = randn({2, 44, 30}, gen), z = randn({2, 44, 30}, gen);
  for (int64_t t : {1, 30, 99}) {
    const Tensor a = ddpm_step(s, xt, x0, t, z), b = ddim_step(s, xt, x0, t, t - 1, 1.0, z);
    const auto va = a.to_vector(), vb = b.to_vector();
    double d = 0;
    for (size_t i = 0; i < va.size(); ++i) d = std::max(d, std::abs(double(va[i]) - vb[i]));
    INFO("t ", t);
    CHECK(d < 1e-5);
  }
  const Tensor d0 = ddim_step(s, xt, x0, 50, 40, 0.0, Tensor()), d1 = ddim_step(s, xt, x0, 50, 40, 0.0, z);
  CHECK(d0.to_vector() == d1.to_vector());
  CHECK(error_of([&] { (void)ddim_step(s, xt, x0, 50, 50, 0.0, z); }).find("previous step") !=
        std::string::npos);
  CHECK(error_of([&] { (void)ddim_step(s, xt, x0, 50, 40, 1.5, z); }).find("eta") != std::string::npos);
  CHECK(error_of([&] { (void)ddpm_step(s, xt, x0, 50, Tensor()); }).find("noise") != std::string::npos);
  CHECK(error_of([&] {
          (void)ddpm_step(s, xt, x0.reshape({2, 30, 44}), 50, z);
        }).find("shape") != std::string::npos);
}

TEST_CASE("sampling steps: DDPM visits all; DDIM's leading, linspace and trailing spacings are diffusers'") {
  const NoiseSchedule s = make_schedule();
  using TS = TimestepSpacing;
  for (TS sp : {TS::Leading, TS::Linspace, TS::Trailing}) {
    const auto all = sampling_steps(s, 100, sp);
    REQUIRE(all.size() == 100);
    for (int i = 0; i < 100; ++i) CHECK(all[static_cast<size_t>(i)] == 99 - i);
    CHECK(timestep_spacing(timestep_spacing_name(sp)) == sp);
  }
  // The lists numpy gives for diffusers' formulas (T = 100), written out.
  using V = std::vector<int64_t>;
  CHECK(sampling_steps(s, 20, TS::Leading) ==
        V{95, 90, 85, 80, 75, 70, 65, 60, 55, 50, 45, 40, 35, 30, 25, 20, 15, 10, 5, 0});
  CHECK(sampling_steps(s, 20, TS::Linspace) ==
        V{99, 94, 89, 83, 78, 73, 68, 63, 57, 52, 47, 42, 36, 31, 26, 21, 16, 10, 5, 0});
  CHECK(sampling_steps(s, 20, TS::Trailing) ==
        V{99, 94, 89, 84, 79, 74, 69, 64, 59, 54, 49, 44, 39, 34, 29, 24, 19, 14, 9, 4});
  CHECK(sampling_steps(s, 25, TS::Leading) ==
        V{96, 92, 88, 84, 80, 76, 72, 68, 64, 60, 56, 52, 48, 44, 40, 36, 32, 28, 24, 20, 16, 12, 8, 4, 0});
  // linspace(0, 99, 25) hits 16.5, 49.5 and 82.5: numpy rounds half to even (16, 50, 82).
  CHECK(sampling_steps(s, 25, TS::Linspace) ==
        V{99, 95, 91, 87, 82, 78, 74, 70, 66, 62, 58, 54, 50, 45, 41, 37, 33, 29, 25, 21, 16, 12, 8, 4, 0});
  CHECK(sampling_steps(s, 25, TS::Trailing) ==
        V{99, 95, 91, 87, 83, 79, 75, 71, 67, 63, 59, 55, 51, 47, 43, 39, 35, 31, 27, 23, 19, 15, 11, 7, 3});
  // ... and the formulas themselves, for other counts (numpy's round is half to even).
  auto np_round = [](double v) {
    const double f = std::floor(v), d = v - f;
    return static_cast<int64_t>(d > 0.5 || (d == 0.5 && std::fmod(f, 2.0) != 0) ? f + 1 : f);
  };
  for (int n : {1, 3, 7, 20, 25, 30, 33, 50, 64, 99, 100}) {
    INFO("count ", n);
    V lead, lin, trail;
    for (int k = 0; k < n; ++k) lead.push_back(k * (100 / n));
    std::reverse(lead.begin(), lead.end());
    for (int k = 0; k < n; ++k) lin.push_back(k == n - 1 ? 99 : np_round(k * (n > 1 ? 99.0 / (n - 1) : 0.0)));
    std::reverse(lin.begin(), lin.end());
    // numpy.arange(100, 0, -r): ceil(100 / r) values 100 - k r.
    const double r = 100.0 / n;
    const auto len = static_cast<int>(std::ceil(100.0 / r));
    for (int k = 0; k < len; ++k) trail.push_back(np_round(100 - k * r) - 1);
    CHECK(sampling_steps(s, n, TS::Leading) == lead);
    CHECK(sampling_steps(s, n, TS::Linspace) == lin);
    CHECK(sampling_steps(s, n, TS::Trailing) == trail);
  }
  CHECK(sampling_steps(s, 30, TS::Leading).front() == 87);
  CHECK(SamplerOptions{}.spacing == TS::Trailing);
  CHECK(error_of([&] { (void)sampling_steps(s, 101, TS::Trailing); }).find("101") != std::string::npos);
  CHECK(error_of([] { (void)timestep_spacing("uniform"); }).find("trailing") != std::string::npos);
}

TEST_CASE("the sampler draws fresh noise at every DDPM step and every DDIM step with eta > 0") {
  const NoiseSchedule s = make_schedule();
  const Model model = [](const Tensor& x, int64_t) { return x * 0.5f; };
  struct Case {
    SamplerOptions opt;
    int draws;  // x_T and one per noisy step
  };
  for (const Case& c : {Case{{}, 100}, Case{{SamplerKind::Ddim, 20, 0.0}, 1},
                        Case{{SamplerKind::Ddim, 20, 0.5, TimestepSpacing::Leading}, 20},
                        Case{{SamplerKind::Ddim, 25, 1.0}, 25}, Case{{SamplerKind::Ddim, 100, 0.0}, 1}}) {
    INFO(sampler_kind_name(c.opt.kind), " ", c.opt.steps, " steps, eta ", c.opt.eta);
    std::vector<int64_t> seen;  // the step each draw serves: x_T, then after each noisy step
    std::vector<int64_t> visited;
    SamplerHooks h;
    h.noise = [&](const Shape& sh, Generator& g) {
      seen.push_back(visited.empty() ? -1 : visited.back());
      return randn(sh, g);
    };
    h.x0 = [&](const Tensor& x0, int64_t t) {
      visited.push_back(t);
      return x0;
    };
    Generator gen(4);
    (void)sample(s, {16}, model, c.opt, gen, h);
    CHECK(static_cast<int>(seen.size()) == c.draws);
    CHECK(seen.front() == -1);  // x_T
    // Each later draw follows a different step (fresh noise per step), none after the last.
    for (size_t i = 1; i < seen.size(); ++i) CHECK(seen[i] == visited[i - 1]);
  }
  // DDIM with eta = 1 over all T steps is DDPM: the same draws give the same chain.
  Generator g1(8), g2(8);
  const Tensor ddpm = sample(s, {256}, model, {}, g1);
  const Tensor ddim = sample(s, {256}, model, {SamplerKind::Ddim, 100, 1.0}, g2);
  const auto a = ddpm.to_vector(), b = ddim.to_vector();
  double d = 0;
  for (size_t i = 0; i < a.size(); ++i) d = std::max(d, std::abs(double(a[i]) - b[i]));
  CHECK(d < 1e-4);
}

TEST_CASE("guidance, the x0 loss with masks, and the sampler's hooks") {
  Generator gen(9);
  const Tensor c = randn({4, 6}, gen), u = randn({4, 6}, gen);
  CHECK(guided(c, u, 1.0).to_vector() == c.contiguous().to_vector());
  CHECK(guided(c, u, 0.0).to_vector() == u.contiguous().to_vector());
  CHECK(guided(c, u, 2.5).at({1, 2}) == doctest::Approx(u.at({1, 2}) + 2.5 * (c.at({1, 2}) - u.at({1, 2}))));

  // Masked loss: only the valid frames count.
  Tensor pred = Tensor::zeros({1, 2, 3}), x0 = Tensor::zeros({1, 2, 3}), mask = Tensor::zeros({1, 1, 3});
  pred.set({0, 0, 0}, 1.f);
  pred.set({0, 1, 0}, 3.f);
  pred.set({0, 1, 2}, 100.f);  // masked out
  mask.set({0, 0, 0}, 1.f);
  mask.set({0, 0, 1}, 1.f);
  CHECK(x0_loss(pred, x0, mask).item() == doctest::Approx((1.0 + 9.0) / 4));

  // Hooks: the noise function replaces randn; the x0 hook sees every prediction.
  const NoiseSchedule s = make_schedule(BetaSchedule::SquaredCosCapV2, 10);
  const Model model = [](const Tensor& x, int64_t) { return x * 0.5f; };
  SamplerHooks zero;
  zero.noise = [](const Shape& sh, Generator&) { return Tensor::zeros(sh); };
  Generator g1(1), g2(2);
  const Tensor a = sample(s, {8}, model, {}, g1, zero), b = sample(s, {8}, model, {}, g2, zero);
  CHECK(a.to_vector() == b.to_vector());  // no randomness left
  for (float v : a.to_vector()) CHECK(v == 0.f);
  int seen = 0;
  SamplerHooks clamp;
  clamp.x0 = [&](const Tensor& x, int64_t t) {
    CHECK(t == 9 - seen);
    ++seen;
    return m23::clamp(x, -0.1f, 0.1f);
  };
  Generator g3(3), g4(3), g5(3);
  const Tensor plain = sample(s, {64}, model, {}, g3), again = sample(s, {64}, model, {}, g4);
  const Tensor hooked = sample(s, {64}, model, {}, g5, clamp);
  CHECK(seen == 10);
  CHECK(plain.to_vector() == again.to_vector());  // deterministic for a seed
  CHECK(plain.to_vector() != hooked.to_vector());
  for (float v : hooked.to_vector()) CHECK(std::abs(v) <= 0.1f + 1e-6f);  // the last step returns x0
  CHECK(error_of([&] {
          Generator g(0);
          (void)sample(s, {4}, model, {SamplerKind::Ddpm, 5, 0}, g);
        }).find("DDIM") != std::string::npos);
  CHECK(error_of([&] {
          Generator g(0);
          (void)sample(
              s, {4}, [](const Tensor&, int64_t) { return Tensor::zeros({3}); }, {}, g);
        }).find("model returned") != std::string::npos);
  CHECK(sampler_kind("ddim") == SamplerKind::Ddim);
  CHECK(error_of([] { (void)sampler_kind("euler"); }).find("ddpm") != std::string::npos);
}
