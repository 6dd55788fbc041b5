#include "nn/modules/init.h"

#include <cmath>

#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::nn::init {

void uniform_(Tensor& t, float lo, float hi, Generator& gen) {
  M23_CHECK(t.defined(), "init::uniform_: undefined tensor");
  M23_CHECK(lo <= hi, "init::uniform_: lo={} > hi={}", lo, hi);
  NoGradGuard ng;
  t.copy_(uniform(t.shape(), lo, hi, gen));
}

void xavier_uniform_(Tensor& t, Generator& gen, float gain) {
  M23_CHECK(t.defined() && t.ndim() == 2,
            "init::xavier_uniform_: expected a 2-D (fan_out, fan_in) tensor, got {}", shape_str(t));
  const double fan_out = static_cast<double>(t.size(0)), fan_in = static_cast<double>(t.size(1));
  const float b = static_cast<float>(gain * std::sqrt(6.0 / (fan_in + fan_out)));
  uniform_(t, -b, b, gen);
}

void xavier_normal_(Tensor& t, Generator& gen, float gain) {
  M23_CHECK(t.defined() && t.ndim() >= 2,
            "init::xavier_normal_: expected a (fan_out, fan_in, ...) tensor of at least 2 dims, got {}",
            shape_str(t));
  double receptive = 1.0;
  for (int d = 2; d < t.ndim(); ++d) receptive *= static_cast<double>(t.size(d));
  const double fan_out = static_cast<double>(t.size(0)) * receptive;
  const double fan_in = static_cast<double>(t.size(1)) * receptive;
  const float sd = static_cast<float>(gain * std::sqrt(2.0 / (fan_in + fan_out)));
  NoGradGuard ng;
  t.copy_(mul(randn(t.shape(), gen), sd));
}

void linear_default_(Tensor& weight, Tensor& bias, Generator& gen) {
  M23_CHECK(weight.defined() && weight.ndim() == 2,
            "init::linear_default_: expected a 2-D (out, in) weight, got {}", shape_str(weight));
  const int64_t in = weight.size(1);
  M23_CHECK(in > 0, "init::linear_default_: weight {} has no input features", weight.shape().str());
  const float b = static_cast<float>(1.0 / std::sqrt(static_cast<double>(in)));
  uniform_(weight, -b, b, gen);
  if (bias.defined()) {
    M23_CHECK(bias.ndim() == 1 && bias.size(0) == weight.size(0),
              "init::linear_default_: bias {} does not match weight {}", bias.shape().str(),
              weight.shape().str());
    uniform_(bias, -b, b, gen);
  }
}

void zeros_(Tensor& t) {
  NoGradGuard ng;
  t.zero_();
}

void ones_(Tensor& t) {
  NoGradGuard ng;
  t.fill_(1.0f);
}

}  // namespace m23::nn::init
