#include "nn/modules/optim.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>
#include <vector>

#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/shape_str.h"
#include "tensor/threads.h"

namespace m23::nn {

namespace {

// Parameters are created contiguous by the modules; the update loops rely on it.
void check_param(const std::string& name, const Tensor& p, const char* who) {
  M23_CHECK(p.defined(), "{}: parameter '{}' is undefined", who, name);
  M23_CHECK(p.is_contiguous(), "{}: parameter '{}' of shape {} is not contiguous", who, name, p.shape());
}

// Elementwise loops over more elements than this run on num_threads() threads (the results do
// not depend on the thread count: every element is computed alone).
constexpr int64_t kGrain = 1 << 15;

// sum(x^2) of n floats in double, over fixed blocks added in order: the same for any thread count.
double sum_squares(const float* x, int64_t n) {
  constexpr int64_t kBlock = 1 << 14;
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<double> part(static_cast<size_t>(blocks), 0.0);
#pragma omp parallel for schedule(static) if (n >= kGrain) num_threads(num_threads())
  for (int64_t b = 0; b < blocks; ++b) {
    double s = 0.0;
    const int64_t end = std::min(n, (b + 1) * kBlock);
    for (int64_t i = b * kBlock; i < end; ++i) s += static_cast<double>(x[i]) * x[i];
    part[static_cast<size_t>(b)] = s;
  }
  double s = 0.0;
  for (double v : part) s += v;
  return s;
}

// A contiguous float32 copy of a gradient (any strides) as a pointer-friendly tensor.
Tensor grad_of(const Tensor& p) {
  Tensor g = p.grad();
  return g.defined() ? g.contiguous() : g;
}

}  // namespace

// ---- AdamW ----

AdamW::AdamW(std::vector<std::pair<std::string, Tensor>> params, AdamWOptions options)
    : opt_(options), params_(std::move(params)) {
  M23_CHECK(opt_.lr >= 0, "AdamW: learning rate {} < 0", opt_.lr);
  M23_CHECK(opt_.eps >= 0, "AdamW: eps {} < 0", opt_.eps);
  M23_CHECK(opt_.beta1 >= 0 && opt_.beta1 < 1 && opt_.beta2 >= 0 && opt_.beta2 < 1,
            "AdamW: betas ({}, {}) must be in [0, 1)", opt_.beta1, opt_.beta2);
  M23_CHECK(opt_.weight_decay >= 0, "AdamW: weight_decay {} < 0", opt_.weight_decay);
  std::set<std::string> seen;
  for (const auto& [n, p] : params_) {
    check_param(n, p, "AdamW");
    M23_CHECK(seen.insert(n).second, "AdamW: parameter name '{}' given twice", n);
  }
}

AdamW::AdamW(const Module& model, AdamWOptions options) : AdamW(model.named_parameters(), options) {}

void AdamW::set_lr(double lr) {
  M23_CHECK(lr >= 0 && std::isfinite(lr), "AdamW: learning rate {} must be finite and >= 0", lr);
  opt_.lr = lr;
}

void AdamW::step() {
  NoGradGuard ng;
  const float b1 = static_cast<float>(opt_.beta1), b2 = static_cast<float>(opt_.beta2);
  const float one_b1 = static_cast<float>(1.0 - opt_.beta1), one_b2 = static_cast<float>(1.0 - opt_.beta2);
  const float decay = static_cast<float>(1.0 - opt_.lr * opt_.weight_decay);
  for (auto& [name, p] : params_) {
    if (!p.requires_grad()) continue;
    const Tensor g = grad_of(p);
    if (!g.defined()) continue;
    M23_CHECK(g.shape() == p.shape(), "AdamW: gradient of '{}' has shape {}, the parameter {}", name,
              g.shape(), p.shape());
    AdamState& s = state_[name];
    if (s.step == 0) {
      s.exp_avg = Tensor::zeros(p.shape());
      s.exp_avg_sq = Tensor::zeros(p.shape());
    }
    s.step += 1;
    const double t = static_cast<double>(s.step);
    const double bc1 = 1.0 - std::pow(opt_.beta1, t);
    const double bc2_sqrt = std::sqrt(1.0 - std::pow(opt_.beta2, t));
    const float neg_step_size = static_cast<float>(-(opt_.lr / bc1));
    const float bc2s = static_cast<float>(bc2_sqrt), eps = static_cast<float>(opt_.eps);
    float* w = p.data();
    float* m = s.exp_avg.data();
    float* v = s.exp_avg_sq.data();
    const float* gp = g.data();
    const int64_t n = p.numel();
    // Each line rounds to float32 where torch's in-place ops do.
#pragma omp parallel for simd schedule(static) if (n >= kGrain) num_threads(num_threads())
    for (int64_t i = 0; i < n; ++i) {
      w[i] = w[i] * decay;
      m[i] = m[i] * b1 + gp[i] * one_b1;
      v[i] = v[i] * b2 + one_b2 * gp[i] * gp[i];  // addcmul: (value * t1) * t2
      const float denom = std::sqrt(v[i]) / bc2s + eps;
      w[i] = w[i] + neg_step_size * (m[i] / denom);
    }
    p.storage()->bump_version();
  }
}

void AdamW::zero_grad() {
  for (auto& [n, p] : params_) p.zero_grad();
}

void AdamW::load_state(const std::map<std::string, AdamState>& state) {
  std::map<std::string, AdamState> fresh;
  for (const auto& [name, s] : state) {
    const Tensor* p = nullptr;
    for (const auto& [n, t] : params_)
      if (n == name) p = &t;
    M23_CHECK(p != nullptr, "AdamW::load_state: state for '{}', which is not a parameter of this optimizer",
              name);
    M23_CHECK(s.step >= 1, "AdamW::load_state: '{}' has step {} (must be >= 1)", name, s.step);
    M23_CHECK(s.exp_avg.defined() && s.exp_avg.shape() == p->shape(),
              "AdamW::load_state: exp_avg of '{}' has shape {}, the parameter {}", name, shape_str(s.exp_avg),
              p->shape());
    M23_CHECK(s.exp_avg_sq.defined() && s.exp_avg_sq.shape() == p->shape(),
              "AdamW::load_state: exp_avg_sq of '{}' has shape {}, the parameter {}", name,
              shape_str(s.exp_avg_sq), p->shape());
    NoGradGuard ng;
    fresh[name] = AdamState{s.step, s.exp_avg.detach().clone(), s.exp_avg_sq.detach().clone()};
  }
  state_ = std::move(fresh);
}

// ---- gradient clipping ----

double clip_grad_norm_(const std::vector<Tensor>& params, double max_norm) {
  M23_CHECK(max_norm >= 0, "clip_grad_norm_: max_norm {} < 0", max_norm);
  NoGradGuard ng;
  std::vector<Tensor> grads;
  double sq = 0.0;
  for (const Tensor& p : params) {
    if (!p.defined()) continue;
    Tensor g = p.grad();
    if (!g.defined()) continue;
    // torch takes the norm of each gradient (in float), then the norm of those norms.
    const Tensor gc = g.contiguous();
    const float norm = static_cast<float>(std::sqrt(sum_squares(gc.data(), gc.numel())));
    sq += static_cast<double>(norm) * norm;
    grads.push_back(g);
  }
  if (grads.empty()) return 0.0;
  const float total = static_cast<float>(std::sqrt(sq));
  const float coef = std::min(1.0f, static_cast<float>(max_norm) / (total + 1e-6f));
  for (Tensor& g : grads) {
    if (!g.is_contiguous()) {
      g.mul_(coef);
      continue;
    }
    float* gp = g.data();
    const int64_t n = g.numel();
#pragma omp parallel for simd schedule(static) if (n >= kGrain) num_threads(num_threads())
    for (int64_t i = 0; i < n; ++i) gp[i] *= coef;
    g.storage()->bump_version();
  }
  return total;
}

double clip_grad_norm_(const Module& model, double max_norm) {
  return clip_grad_norm_(model.trainable_parameters(), max_norm);
}

// ---- EMA ----

EMA::EMA(const Module& model, double decay, bool include_frozen) : decay_(decay) {
  M23_CHECK(decay >= 0 && decay <= 1, "EMA: decay {} outside [0, 1]", decay);
  NoGradGuard ng;
  for (const auto& [n, p] : include_frozen ? model.named_parameters() : model.named_trainable_parameters())
    shadow_[n] = p.detach().clone();
}

void EMA::update(const Module& model) { update(model, decay_); }

void EMA::update(const Module& model, double decay) {
  M23_CHECK(decay >= 0 && decay <= 1, "EMA::update: decay must be in [0, 1], got {}", decay);
  NoGradGuard ng;
  const float d = static_cast<float>(decay), one_d = static_cast<float>(1.0 - decay);
  for (auto& [n, e] : shadow_) {
    const Tensor w = model.parameter(n).detach().contiguous();
    M23_CHECK(w.shape() == e.shape(), "EMA::update: '{}' has shape {}, the average {}", n, w.shape(),
              e.shape());
    float* ep = e.data();
    const float* wp = w.data();
    const int64_t k = e.numel();
#pragma omp parallel for simd schedule(static) if (k >= kGrain) num_threads(num_threads())
    for (int64_t i = 0; i < k; ++i) ep[i] = d * ep[i] + one_d * wp[i];
  }
}

void EMA::copy_to(Module& model) const {
  NoGradGuard ng;
  for (const auto& [n, e] : shadow_) {
    Tensor p = model.parameter(n);
    M23_CHECK(p.shape() == e.shape(), "EMA::copy_to: '{}' has shape {}, the average {}", n, p.shape(),
              e.shape());
    p.copy_(e);
  }
}

void EMA::load_shadow(const std::map<std::string, Tensor>& shadow) {
  M23_CHECK(shadow.size() == shadow_.size(), "EMA::load_shadow: {} averages given, {} expected",
            shadow.size(), shadow_.size());
  std::map<std::string, Tensor> fresh;
  NoGradGuard ng;
  for (const auto& [n, e] : shadow_) {
    auto it = shadow.find(n);
    M23_CHECK(it != shadow.end(), "EMA::load_shadow: no average for '{}'", n);
    M23_CHECK(it->second.defined() && it->second.shape() == e.shape(),
              "EMA::load_shadow: '{}' has shape {}, expected {}", n, shape_str(it->second), e.shape());
    fresh[n] = it->second.detach().clone();
  }
  shadow_ = std::move(fresh);
}

// ---- learning-rate schedules ----

double warmup_lr(int64_t step, double base_lr, int64_t warmup_steps) {
  M23_CHECK(step >= 0 && warmup_steps >= 0, "warmup_lr: step {} and warmup_steps {} must be >= 0", step,
            warmup_steps);
  if (warmup_steps == 0) return base_lr;
  return base_lr * std::min(1.0, static_cast<double>(step + 1) / static_cast<double>(warmup_steps));
}

double cosine_lr(int64_t step, double base_lr, int64_t warmup_steps, int64_t total_steps, double min_lr) {
  M23_CHECK(
      step >= 0 && warmup_steps >= 0 && total_steps > warmup_steps,
      "cosine_lr: need step >= 0, warmup_steps >= 0 and total_steps > warmup_steps (got step {}, warmup "
      "{}, total {})",
      step, warmup_steps, total_steps);
  if (step < warmup_steps) return warmup_lr(step, base_lr, warmup_steps);
  const double s = std::min(
      1.0, static_cast<double>(step - warmup_steps) / static_cast<double>(total_steps - warmup_steps));
  return min_lr + (base_lr - min_lr) * 0.5 * (1.0 + std::cos(std::numbers::pi * s));
}

}  // namespace m23::nn
