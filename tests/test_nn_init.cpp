// nn/modules/init.h as the layers use it, against PyTorch's documented initialisation (every parity
// test overwrites the weights, so these are the only checks of a fresh model's distributions):
//   nn.Linear           weight, bias ~ U(-1/sqrt(in), 1/sqrt(in))   (kaiming_uniform_(a=sqrt(5)))
//   nn.Conv1d           weight, bias ~ U(-1/sqrt(in*k), 1/sqrt(in*k))
//   nn.GRU              every parameter ~ U(-1/sqrt(H), 1/sqrt(H))
//   nn.MultiheadAttention  in_proj_weight xavier_uniform_: U(-a, a), a = sqrt(6 / (D + 3D));
//                       in_proj_bias and out_proj.bias 0; out_proj.weight as nn.Linear
//   nn.LayerNorm        weight 1, bias 0
//   nn.Embedding        N(0, std^2)
// For each uniform: every value inside the bound, the extremes near it, mean ~ 0, variance ~ a^2/3
// (within 5 standard errors); for the normal, mean and std. Drawn with large layers so that the
// moments are tight.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "nn/modules/conv1d.h"
#include "nn/modules/layers.h"
#include "nn/modules/recurrent.h"
#include "nn/modules/transformer.h"
#include "tensor/rng.h"

using namespace m23;
using namespace m23::nn;

namespace {

struct Moments {
  double mean = 0, var = 0, lo = 0, hi = 0;
  int64_t n = 0;
};

Moments moments(const Tensor& t) {
  const std::vector<float> v = t.to_vector();
  Moments m;
  m.n = static_cast<int64_t>(v.size());
  double s = 0, q = 0;
  for (float x : v) s += x, q += static_cast<double>(x) * x;
  m.mean = s / static_cast<double>(m.n);
  m.var = q / static_cast<double>(m.n) - m.mean * m.mean;
  m.lo = *std::min_element(v.begin(), v.end());
  m.hi = *std::max_element(v.begin(), v.end());
  return m;
}

// U(-a, a): mean 0 (sd a/sqrt(3n)), variance a^2/3 (sd of the estimate a^2 sqrt(4/45n)).
void check_uniform(const Tensor& t, double a, const std::string& what) {
  const Moments m = moments(t);
  INFO(what, ": n ", m.n, " bound ", a, " min ", m.lo, " max ", m.hi, " mean ", m.mean, " var ", m.var);
  const double n = static_cast<double>(m.n);
  CHECK(m.lo >= -a);
  CHECK(m.hi <= a);
  CHECK(m.lo < -a * (1 - 20.0 / n));  // the extremes of n uniforms reach within ~a/n of the bound
  CHECK(m.hi > a * (1 - 20.0 / n));
  CHECK(std::abs(m.mean) < 5 * a / std::sqrt(3 * n));
  CHECK(std::abs(m.var - a * a / 3) < 5 * a * a * std::sqrt(4.0 / (45 * n)));
}

void check_constant(const Tensor& t, float value, const std::string& what) {
  INFO(what);
  for (float x : t.to_vector()) REQUIRE(x == value);
}

}  // namespace

TEST_CASE("init: nn.Linear's kaiming-uniform weight and bias") {
  Generator gen(1);
  Linear lin(400, 300, gen);
  check_uniform(lin.weight(), 1 / std::sqrt(400.0), "Linear weight");
  check_uniform(lin.bias(), 1 / std::sqrt(400.0), "Linear bias");
  Linear other(400, 300, gen);  // the stream moves on: another draw
  CHECK(other.weight().to_vector() != lin.weight().to_vector());
}

TEST_CASE("init: nn.Conv1d's weight and bias bound by in_channels x kernel") {
  Generator gen(2);
  Conv1d conv(64, 512, 3, gen);
  const double a = 1 / std::sqrt(64.0 * 3);
  check_uniform(conv.weight(), a, "Conv1d weight");
  check_uniform(conv.bias(), a, "Conv1d bias");
}

TEST_CASE("init: nn.GRU's parameters by the hidden size") {
  Generator gen(3);
  GRU gru(300, 256, gen, true);
  for (const auto& [name, p] : gru.named_parameters()) check_uniform(p, 1 / std::sqrt(256.0), "GRU " + name);
}

TEST_CASE("init: nn.MultiheadAttention's xavier in-projection, zero biases, Linear out-projection") {
  Generator gen(4);
  const int64_t D = 256;
  MultiheadAttention mha(D, 4, gen);
  int64_t seen = 0;
  for (const auto& [name, p] : mha.named_parameters()) {
    ++seen;
    if (name == "in_proj_weight")
      check_uniform(p, std::sqrt(6.0 / static_cast<double>(D + 3 * D)), name);
    else if (name == "in_proj_bias" || name == "out_proj.bias")
      check_constant(p, 0.f, name);
    else if (name == "out_proj.weight")
      check_uniform(p, 1 / std::sqrt(static_cast<double>(D)), name);
    else
      FAIL("unexpected parameter " << name);
  }
  CHECK(seen == 4);
}

TEST_CASE("init: nn.LayerNorm ones and zeros; nn.Embedding normal") {
  LayerNorm ln(128);
  check_constant(ln.weight(), 1.f, "LayerNorm weight");
  check_constant(ln.bias(), 0.f, "LayerNorm bias");
  Generator gen(5);
  for (float sd : {1.0f, 0.02f}) {
    Embedding emb(1000, 200, gen, sd);
    const Moments m = moments(emb.weight());
    INFO("std ", sd, ": mean ", m.mean, " var ", m.var);
    const double n = static_cast<double>(m.n);
    CHECK(std::abs(m.mean) < 5 * sd / std::sqrt(n));
    CHECK(std::abs(std::sqrt(m.var) - sd) < 5 * sd / std::sqrt(2 * n));
  }
}
