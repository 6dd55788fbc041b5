#include "tests/gradcheck.h"

#include <cmath>

#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/rng.h"

namespace m23::testing {
namespace {

double weighted_sum(const Tensor& y, const Tensor& r) {
  const std::vector<float> yv = y.to_vector(), rv = r.to_vector();
  double s = 0.0;
  for (size_t i = 0; i < yv.size(); ++i) s += static_cast<double>(yv[i]) * rv[i];
  return s;
}

std::string multi_index(const Shape& s, int64_t flat) {
  std::string out = "(";
  std::vector<int64_t> idx(static_cast<size_t>(s.ndim()));
  for (int d = s.ndim() - 1; d >= 0; --d) {
    idx[static_cast<size_t>(d)] = flat % s[d];
    flat /= s[d];
  }
  for (size_t i = 0; i < idx.size(); ++i) out += (i ? ", " : "") + std::to_string(idx[i]);
  return out + ")";
}

}  // namespace

GradCheckResult check_gradients(const std::string& op, const Fn& f, const std::vector<Tensor>& inputs,
                                const GradCheckOptions& opt) {
  GradCheckResult res;
  for (const Tensor& x : inputs) {
    M23_CHECK(!x.defined() || x.is_leaf(), "check_gradients({}): inputs must be leaves", op);
    M23_CHECK(!x.defined() || x.is_contiguous(),
              "check_gradients({}): inputs must be contiguous leaves "
              "(make views inside f)",
              op);
  }
  std::vector<Tensor> xs = inputs;
  for (Tensor& x : xs)
    if (x.defined()) x.zero_grad();

  Tensor y = f(xs);
  Generator gen(opt.seed);
  const Tensor r = randn(y.shape(), gen);
  Tensor loss = sum(mul(y, r));
  loss.backward();

  for (size_t i = 0; i < xs.size(); ++i) {
    Tensor& x = xs[i];
    if (!x.defined() || !x.requires_grad()) continue;
    const Tensor g = x.grad();
    if (!g.defined()) {
      res.ok = false;
      res.message = fmt::format("{}: input {} requires grad but backward gave it no gradient", op, i);
      return res;
    }
    const std::vector<float> gv = g.to_vector();
    const int64_t n = x.numel();
    // Evenly spaced sample (all elements when n <= samples), plus the last element.
    std::vector<int64_t> picks;
    if (n <= opt.samples) {
      for (int64_t j = 0; j < n; ++j) picks.push_back(j);
    } else {
      Generator pick_gen(opt.seed + 7 * i + 1);
      for (int s = 0; s < opt.samples - 1; ++s)
        picks.push_back(std::min<int64_t>(
            n - 1, static_cast<int64_t>(uniform_at(pick_gen.seed(), static_cast<uint64_t>(s)) *
                                        static_cast<float>(n))));
      picks.push_back(n - 1);
    }
    float* p = x.data();
    for (int64_t j : picks) {
      const float orig = p[j];
      double lp, lm;
      {
        NoGradGuard ng;
        p[j] = orig + opt.eps;
        lp = weighted_sum(f(xs), r);
        p[j] = orig - opt.eps;
        lm = weighted_sum(f(xs), r);
        p[j] = orig;
      }
      // The perturbation actually applied is the float difference (orig +- eps rounded).
      const double h = static_cast<double>(orig + opt.eps) - static_cast<double>(orig - opt.eps);
      const double numeric = (lp - lm) / h;
      const double analytic = gv[static_cast<size_t>(j)];
      const double tol = opt.atol + opt.rtol * std::max(std::fabs(analytic), std::fabs(numeric));
      ++res.checked;
      if (!(std::fabs(analytic - numeric) <= tol)) {
        res.ok = false;
        res.message = fmt::format(
            "gradcheck {}: input {} of shape {}, element {} (flat {}): analytic {:.6g} vs numeric {:.6g} "
            "(|diff| {:.3g} > tol {:.3g})",
            op, i, x.shape(), multi_index(x.shape(), j), j, analytic, numeric, std::fabs(analytic - numeric),
            tol);
        return res;
      }
    }
  }
  res.message = fmt::format("{}: {} elements agree", op, res.checked);
  return res;
}

Tensor randn_leaf(const Shape& shape, uint64_t seed, float scale) {
  Generator g(seed);
  Tensor t = randn(shape, g);
  if (scale != 1.0f) t = mul(t, scale);
  t.requires_grad_(true);
  return t;
}

Tensor randn_leaf_away_from_zero(const Shape& shape, uint64_t seed, float margin) {
  Generator g(seed);
  Tensor t = randn(shape, g);
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i)
    if (std::fabs(p[i]) < margin) p[i] = p[i] < 0 ? p[i] - margin : p[i] + margin;
  t.requires_grad_(true);
  return t;
}

}  // namespace m23::testing
