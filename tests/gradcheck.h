#pragma once
// check_gradients: the analytic gradient of every input against central differences.
//
// loss = sum(f(x) * R) with a fixed random R (a plain sum would hide wrong softmax/layer-norm
// backwards, whose gradients sum to zero along a row), evaluated in double. For each input that
// requires grad, up to `samples` elements (all of them for small inputs) are perturbed by +-eps;
// an element fails when |analytic - numeric| > atol + rtol * max(|analytic|, |numeric|). The
// message names the op, the input, the element (flat and multi-index) and both values.
// Inputs near a kink (relu, abs, max, clamp) must be chosen away from it by the caller.
#include <functional>
#include <string>
#include <vector>

#include "tensor/tensor.h"

namespace m23::testing {

struct GradCheckOptions {
  float eps = 1e-2f;
  double atol = 2e-3;
  double rtol = 1e-2;
  int samples = 64;  // elements checked per input
  uint64_t seed = 1234;
};

struct GradCheckResult {
  bool ok = true;
  int checked = 0;      // elements compared
  std::string message;  // first failure (or a summary)
};

using Fn = std::function<Tensor(const std::vector<Tensor>&)>;

// `inputs` are leaves; those with requires_grad are checked. f must be deterministic (a dropout
// inside f must use a Generator seeded inside f).
GradCheckResult check_gradients(const std::string& op, const Fn& f, const std::vector<Tensor>& inputs,
                                const GradCheckOptions& opt = {});

// A leaf tensor of N(0,1) values (scaled) that requires grad.
Tensor randn_leaf(const Shape& shape, uint64_t seed, float scale = 1.0f);
// Same, with every |value| >= margin (away from kinks at 0).
Tensor randn_leaf_away_from_zero(const Shape& shape, uint64_t seed, float margin);

}  // namespace m23::testing
