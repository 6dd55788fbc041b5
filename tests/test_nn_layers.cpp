// nn layers: Linear, LayerNorm, Dropout, GELU, SiLU, MLP, PositionalEncoding, TimestepEmbedder —
// gradient checks, shape errors, and PyTorch parity (fixtures from gen_nn_fixtures.py).
#include <doctest/doctest.h>

#include <cmath>

#include "nn/modules/layers.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tests/gradcheck.h"
#include "tests/nn_test_util.h"

using namespace m23;
using namespace m23::nn;
using m23::testing::check_gradients;
using m23::testing::expect_close;
using m23::testing::fixture;
using m23::testing::randn_leaf;

namespace {

// Checks the gradients of the input x and of every parameter of `m` for y = f(x).
void gradcheck_module(const std::string& name, Module& m, const Tensor& x,
                      const std::function<Tensor(const Tensor&)>& f) {
  std::vector<Tensor> inputs{x};
  for (const Tensor& p : m.parameters()) inputs.push_back(p);
  const auto res = check_gradients(
      name, [&](const std::vector<Tensor>& in) { return f(in[0]); }, inputs);
  CHECK_MESSAGE(res.ok, res.message);
  CHECK(res.checked > 0);
}

// Gives a LayerNorm non-trivial weights so that their gradients are exercised.
void perturb(Module& m, uint64_t seed) {
  Generator g(seed);
  NoGradGuard ng;
  for (Tensor p : m.parameters()) p.add_(randn(p.shape(), g), 0.3f);
}

}  // namespace

TEST_CASE("Linear: parameters, initialisation bounds, forward, shape errors") {
  Generator gen(11);
  Linear lin(6, 3, gen);
  CHECK(lin.weight().shape() == Shape{3, 6});
  CHECK(lin.bias().shape() == Shape{3});
  const float bound = 1.0f / std::sqrt(6.0f);
  float wmax = 0;
  for (float v : lin.weight().to_vector()) wmax = std::max(wmax, std::fabs(v));
  for (float v : lin.bias().to_vector()) CHECK(std::fabs(v) <= bound);
  CHECK(wmax <= bound);
  CHECK(wmax > 0.5f * bound);  // really drawn, not zeros

  Generator g2(12);
  const Tensor x = randn({2, 5, 6}, g2);
  const Tensor y = lin.forward(x);
  CHECK(y.shape() == Shape{2, 5, 3});
  // y[1, 4, 2] by hand
  double s = lin.bias().at({2});
  for (int64_t k = 0; k < 6; ++k) s += static_cast<double>(x.at({1, 4, k})) * lin.weight().at({2, k});
  CHECK(y.at({1, 4, 2}) == doctest::Approx(s).epsilon(1e-5));

  CHECK_ERROR(lin.forward(Tensor::zeros({2, 5})), "Linear(6 -> 3)", "(2, 5)", "last dim 6");
  CHECK_ERROR(lin.forward(Tensor()), "Linear(6 -> 3)", "undefined");
  CHECK_ERROR(Linear(0, 3, gen), "Linear", "positive");

  Linear nb(4, 2, gen, /*bias=*/false);
  CHECK(nb.named_parameters().size() == 1);
  CHECK(!nb.bias().defined());
  CHECK(nb.describe() == "Linear(4 -> 2, no bias)");
}

TEST_CASE("gradcheck: Linear, LayerNorm, MLP (GELU and SiLU)") {
  Generator gen(13);
  {
    Linear lin(5, 4, gen);
    gradcheck_module("Linear", lin, randn_leaf({3, 2, 5}, 1),
                     [&](const Tensor& x) { return lin.forward(x); });
    Linear nb(5, 4, gen, false);
    gradcheck_module("Linear(no bias)", nb, randn_leaf({3, 5}, 2),
                     [&](const Tensor& x) { return nb.forward(x); });
  }
  {
    LayerNorm ln(6);
    perturb(ln, 3);
    gradcheck_module("LayerNorm", ln, randn_leaf({4, 6}, 4), [&](const Tensor& x) { return ln.forward(x); });
  }
  for (Activation act : {Activation::GELU, Activation::SiLU}) {
    MLP mlp(4, 7, 3, gen, act);
    gradcheck_module(act == Activation::GELU ? "MLP(GELU)" : "MLP(SiLU)", mlp, randn_leaf({5, 4}, 5),
                     [&](const Tensor& x) { return mlp.forward(x); });
  }
  {
    GELU g;
    SiLU s;
    gradcheck_module("GELU", g, randn_leaf({10}, 6), [&](const Tensor& x) { return g.forward(x); });
    gradcheck_module("SiLU", s, randn_leaf({10}, 7), [&](const Tensor& x) { return s.forward(x); });
  }
}

TEST_CASE("LayerNorm: normalises rows, eps, shape errors") {
  LayerNorm ln(8, 1e-5f);
  CHECK(ln.weight().to_vector() == std::vector<float>(8, 1.0f));
  CHECK(ln.bias().to_vector() == std::vector<float>(8, 0.0f));
  Generator g(14);
  const Tensor x = add(mul(randn({3, 8}, g), 4.0f), 2.0f);
  const Tensor y = ln.forward(x);
  for (int64_t r = 0; r < 3; ++r) {
    double m = 0, v = 0;
    for (int64_t i = 0; i < 8; ++i) m += y.at({r, i});
    m /= 8;
    for (int64_t i = 0; i < 8; ++i) v += (y.at({r, i}) - m) * (y.at({r, i}) - m);
    CHECK(m == doctest::Approx(0).epsilon(1e-5).scale(1));
    CHECK(v / 8 == doctest::Approx(1).epsilon(1e-4));
  }
  CHECK_ERROR(ln.forward(Tensor::zeros({3, 7})), "LayerNorm(8)", "(3, 7)");
  CHECK_ERROR(LayerNorm(8, 0.0f), "eps");
}

TEST_CASE("Dropout: identity in eval and at p = 0, masks and gradient in training") {
  auto gen = std::make_shared<Generator>(21);
  Dropout d(0.25f, gen);
  const Tensor x = randn_leaf({4000}, 8);
  d.eval();
  CHECK(d.forward(x).storage() == x.storage());  // no copy
  d.train();
  Dropout d0(0.0f);
  CHECK(d0.forward(x).storage() == x.storage());

  const Tensor y1 = d.forward(x), y2 = d.forward(x);
  CHECK(!m23::testing::same_values(y1, y2));  // the shared generator advanced
  const auto xv = x.to_vector(), yv = y1.to_vector();
  int dropped = 0;
  for (size_t i = 0; i < xv.size(); ++i) {
    if (yv[i] == 0.0f) {
      ++dropped;
    } else {
      CHECK(yv[i] == doctest::Approx(xv[i] / 0.75f));
    }
  }
  CHECK(dropped > 900);
  CHECK(dropped < 1100);

  // Gradient = the mask scaled by 1/(1-p); deterministic when the generator is reset inside f.
  const auto res = check_gradients("Dropout",
                                   [&](const std::vector<Tensor>& in) {
                                     gen->set_state(99, 0);
                                     return d.forward(in[0]);
                                   },
                                   {randn_leaf({50}, 9)});
  CHECK_MESSAGE(res.ok, res.message);

  CHECK_ERROR(Dropout(0.1f), "Generator is required");
  CHECK_ERROR(Dropout(1.0f, gen), "[0, 1)");
  CHECK_ERROR(Dropout(-0.1f, gen), "[0, 1)");
}

TEST_CASE("PositionalEncoding: PyTorch's table, forward, buffer not a parameter, errors") {
  PositionalEncoding pe(64, 5000, 0.0f);
  CHECK(pe.pe().shape() == Shape{5000, 64});
  CHECK(pe.named_parameters().empty());
  const auto pos = m23::testing::fixture_int("pe", "pos");
  const Tensor rows = pe.rows(pos);
  // Arguments up to 4999 rad: one float ulp of pos * div is ~5e-4 there, so compare the early
  // positions tightly and the far ones at the float resolution of their argument.
  const Tensor want = fixture("pe", "rows");
  expect_close(rows.slice(0, 0, 6), want.slice(0, 0, 6), "pe rows 0..196", 2e-6, 0);
  expect_close(rows.slice(0, 6, 8), want.slice(0, 6, 8), "pe rows 999, 4999", 1e-3, 0);
  CHECK(pe.pe().at({0, 0}) == 0.0f);
  CHECK(pe.pe().at({0, 1}) == 1.0f);

  Generator g(15);
  const Tensor x = randn({5, 2, 3, 64}, g);  // (L, B, V, D)
  const Tensor y = pe.forward(x);
  CHECK(y.shape() == x.shape());
  CHECK(y.at({3, 1, 2, 10}) == x.at({3, 1, 2, 10}) + pe.pe().at({3, 10}));
  CHECK(y.at({4, 0, 1, 63}) == x.at({4, 0, 1, 63}) + pe.pe().at({4, 63}));

  PositionalEncoding pe_grad(8, 20, 0.1f, std::make_shared<Generator>(5));
  pe_grad.dropout().generator()->set_state(5, 0);
  const auto res = check_gradients("PositionalEncoding",
                                   [&](const std::vector<Tensor>& in) {
                                     pe_grad.dropout().generator()->set_state(5, 0);
                                     return pe_grad.forward(in[0]);
                                   },
                                   {randn_leaf({6, 3, 8}, 10)});
  CHECK_MESSAGE(res.ok, res.message);

  PositionalEncoding small(8, 4, 0.0f);
  CHECK_ERROR(small.forward(Tensor::zeros({5, 1, 8})), "PositionalEncoding(D=8, max_len=4)",
              "sequence length 5");
  CHECK_ERROR(small.forward(Tensor::zeros({3, 1, 6})), "PositionalEncoding", "(3, 1, 6)", "last dim 8");
  CHECK_ERROR(small.rows(std::vector<int64_t>{1, 4}), "t[1] = 4", "[0, 4)");
  CHECK_ERROR(PositionalEncoding(7), "even");
}

TEST_CASE("TimestepEmbedder: published parameter names, PyTorch parity, gradcheck") {
  auto pe = std::make_shared<PositionalEncoding>(16, 5000, 0.0f);
  Generator gen(16);
  TimestepEmbedder te(16, pe, gen);
  std::vector<std::string> names;
  for (const auto& [n, p] : te.named_parameters()) names.push_back(n);
  CHECK(names == std::vector<std::string>{"time_embed.0.weight", "time_embed.0.bias", "time_embed.2.weight",
                                          "time_embed.2.bias"});
  {
    NoGradGuard ng;
    for (auto [n, p] : te.named_parameters()) {
      std::string key = n.substr(std::string("time_embed.").size());
      key[1] = '_';
      p.copy_(fixture("timestep", key));
    }
  }
  const auto t = m23::testing::fixture_int("timestep", "t");
  const Tensor out = te.forward(t);
  expect_close(out, fixture("timestep", "out"), "timestep out", 1e-5, 1e-4);
  sum(mul(out, fixture("timestep", "R"))).backward();
  for (const auto& [n, p] : te.named_parameters()) {
    std::string key = n.substr(std::string("time_embed.").size());
    key[1] = '_';
    expect_close(p.grad(), fixture("timestep", "grad_" + key), "timestep grad " + n, 1e-5, 1e-4);
  }

  std::vector<Tensor> inputs = te.parameters();
  const std::vector<int64_t> steps{3, 0, 917};
  const auto res = check_gradients(
      "TimestepEmbedder", [&](const std::vector<Tensor>&) { return te.forward(steps); }, inputs);
  CHECK_MESSAGE(res.ok, res.message);

  CHECK_ERROR(te.forward(std::vector<int64_t>{5000}), "5000", "[0, 5000)");
  CHECK_ERROR(TimestepEmbedder(8, pe, gen), "dim 8", "dim 16");
}
