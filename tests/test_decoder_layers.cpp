// The Transformer layer modules (nn/transformer.h): parameter names and order as torch's, PyTorch
// parity of TransformerDecoderLayer and of the peer's MVDecoderLayer (forward and every gradient,
// fixtures from tests/fixtures/gen_layer_fixtures.py), gradient checks, the zero-initialised
// view-attention block, shape errors.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "gradcheck.h"
#include "nn/modules/transformer.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tests/fixture.h"
#include "tests/skip.h"

using namespace m23;

namespace {

using m23::testing::Fixture;

Tensor fixture(const std::string& c, const std::string& key) { return Fixture("layers", c)(key); }

// max |got - want| <= rel * max |want| + 1e-7: relative to the tensor's scale, so that elements
// that cancel to ~0 do not demand more digits than fp32 sums have.
void expect_close(const Tensor& got, const Tensor& want, const std::string& what, double rel) {
  REQUIRE_MESSAGE(got.defined(), what, ": no value");
  REQUIRE_MESSAGE(got.shape() == want.shape(), what, ": shape ", got.shape().str(), " vs ",
                  want.shape().str());
  const auto g = got.to_vector(), w = want.to_vector();
  double scale = 0, worst = 0;
  size_t at = 0;
  for (float v : w) scale = std::max(scale, static_cast<double>(std::fabs(v)));
  for (size_t i = 0; i < g.size(); ++i) {
    const double d = std::isnan(g[i]) ? INFINITY : std::fabs(static_cast<double>(g[i]) - w[i]);
    if (d > worst) worst = d, at = i;
  }
  CHECK_MESSAGE(worst <= rel * scale + 1e-7, what, ": element ", at, " is ", g[at], ", PyTorch has ", w[at],
                " (max |error| ", worst, ", scale ", scale, ")");
}

// Loads every "param.<name>" fixture into the module's parameter of that name; the module must
// have exactly the fixture's parameters, in torch's order.
void load_params(nn::Module& m, const std::string& c, const std::vector<std::string>& torch_order) {
  const auto params = m.named_parameters();
  REQUIRE(params.size() == torch_order.size());
  NoGradGuard ng;
  for (size_t i = 0; i < params.size(); ++i) {
    CHECK_MESSAGE(params[i].first == torch_order[i], "parameter ", i, ": m23 ", params[i].first, ", torch ",
                  torch_order[i]);
    Tensor p = params[i].second;
    p.copy_(fixture(c, "param." + params[i].first));
  }
}

const std::vector<std::string> kDecoderNames = {"self_attn.in_proj_weight",
                                                "self_attn.in_proj_bias",
                                                "self_attn.out_proj.weight",
                                                "self_attn.out_proj.bias",
                                                "multihead_attn.in_proj_weight",
                                                "multihead_attn.in_proj_bias",
                                                "multihead_attn.out_proj.weight",
                                                "multihead_attn.out_proj.bias",
                                                "linear1.weight",
                                                "linear1.bias",
                                                "linear2.weight",
                                                "linear2.bias",
                                                "norm1.weight",
                                                "norm1.bias",
                                                "norm2.weight",
                                                "norm2.bias",
                                                "norm3.weight",
                                                "norm3.bias"};

std::vector<std::string> mv_names() {
  std::vector<std::string> n = {
      "mv_norm.weight",          "mv_norm.bias",          "mv_attn.in_proj_weight", "mv_attn.in_proj_bias",
      "mv_attn.out_proj.weight", "mv_attn.out_proj.bias", "mv_linear.weight",       "mv_linear.bias"};
  n.insert(n.end(), kDecoderNames.begin(), kDecoderNames.end());
  return n;
}

const nn::DecoderLayerConfig kSmall{16, 4, 24, 0.0f};

template <class Layer>
void check_parity(Layer& layer, const std::string& c, const std::vector<std::string>& names) {
  if (!Fixture::exists("layers", c)) {
    m23::testing::skip("fixture missing: " + Fixture::path("layers", c).string() +
                       " (tests/fixtures/gen_layer_fixtures.py)");
    return;
  }
  load_params(layer, c, names);
  Tensor x = fixture(c, "x"), mem = fixture(c, "memory");
  x.requires_grad_();
  mem.requires_grad_();
  Tensor out = layer.forward(x, mem, fixture(c, "tgt_pad"), fixture(c, "mem_pad"));
  expect_close(out, fixture(c, "out"), c + " out", 1e-5);
  sum(mul(out, fixture(c, "R"))).backward();
  expect_close(x.grad(), fixture(c, "grad_x"), c + " grad_x", 1e-5);
  expect_close(mem.grad(), fixture(c, "grad_memory"), c + " grad_memory", 1e-5);
  for (const auto& [name, p] : layer.named_parameters())
    expect_close(p.grad(), fixture(c, "grad." + name), c + " grad." + name, 1e-5);
}

}  // namespace

TEST_CASE("TransformerDecoderLayer: torch's parameter names and order, PyTorch parity") {
  Generator gen(1);
  nn::TransformerDecoderLayer layer(kSmall, gen);
  check_parity(layer, "decoder", kDecoderNames);
}

TEST_CASE("MVTransformerDecoderLayer: the peer's parameter names and order, PyTorch parity") {
  Generator gen(1);
  nn::MVTransformerDecoderLayer layer(kSmall, gen);
  check_parity(layer, "mv", mv_names());
}

TEST_CASE("MVTransformerDecoderLayer: a fresh layer computes what its 2D layer does (mv_linear = 0)") {
  Generator g1(5), g2(5);
  nn::MVTransformerDecoderLayer mv(kSmall, g1);
  nn::TransformerDecoderLayer plain(kSmall, g2);
  {  // copy the shared parameters by name (the 2D model's checkpoint loaded into the MV one)
    NoGradGuard ng;
    for (auto& [name, p] : plain.named_parameters()) {
      Tensor q = mv.parameter(name);
      q.copy_(p);
    }
  }
  CHECK(mv.parameter("mv_linear.weight").to_vector() == std::vector<float>(16 * 16, 0.0f));
  Generator g(9);
  const int64_t B = 2, V = 3, L = 5, M = 4;
  Tensor x = randn({B, V, L, 16}, g), mem = randn({B * V, M, 16}, g);
  Tensor a = mv.forward(x, mem), b = plain.forward(x.reshape({B * V, L, 16}), mem).reshape({B, V, L, 16});
  CHECK(a.to_vector() == b.to_vector());
}

TEST_CASE("decoder layers: gradient checks (finite differences) on tiny sizes") {
  const nn::DecoderLayerConfig tiny{8, 2, 12, 0.0f};
  Generator gen(3);
  nn::MVTransformerDecoderLayer layer(tiny, gen);
  {  // make the view-attention block live (it starts at zero)
    NoGradGuard ng;
    Generator g(4);
    Tensor w = layer.parameter("mv_linear.weight");
    w.copy_(randn(w.shape(), g) * 0.3f);
  }
  const int64_t B = 1, V = 3, L = 4, M = 3;
  Tensor tgt_pad = Tensor::zeros({B * V, L}), mem_pad = Tensor::zeros({B * V, M});
  {
    NoGradGuard ng;
    tgt_pad.copy_(
        Tensor::from_data({B * V, L}, std::vector<float>{0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1}.data()));
    mem_pad.copy_(Tensor::from_data({B * V, M}, std::vector<float>{0, 0, 1, 0, 0, 1, 0, 0, 1}.data()));
  }
  std::vector<Tensor> inputs = {testing::randn_leaf({B, V, L, 8}, 11),
                                testing::randn_leaf({B * V, M, 8}, 12)};
  std::vector<std::string> names;
  for (auto& [name, p] : layer.named_parameters()) {
    inputs.push_back(p);
    names.push_back(name);
  }
  testing::GradCheckOptions opt;
  opt.samples = 16;
  opt.eps = 3e-3f;  // mv_norm of a small mv_linear output curves fast: eps 1e-2 misses by ~2%
  const auto r = testing::check_gradients(
      "MVTransformerDecoderLayer",
      [&](const std::vector<Tensor>& in) { return layer.forward(in[0], in[1], tgt_pad, mem_pad); }, inputs,
      opt);
  CHECK_MESSAGE(r.ok, r.message);
  CHECK(r.checked > 100);
}

TEST_CASE("decoder layers: shape errors name the layer and the shapes") {
  Generator gen(1);
  nn::MVTransformerDecoderLayer mv(kSmall, gen);
  nn::TransformerDecoderLayer plain(kSmall, gen);
  Tensor x = Tensor::zeros({2, 3, 5, 16}), mem = Tensor::zeros({6, 4, 16});
  CHECK_THROWS_WITH_AS(mv.forward(Tensor::zeros({2, 3, 5, 15}), mem), doctest::Contains("(B, V, L, 16)"),
                       Error);
  CHECK_THROWS_WITH_AS(mv.forward(x, Tensor::zeros({5, 4, 16})),
                       doctest::Contains("memory must be (6, M, 16)"), Error);
  CHECK_THROWS_WITH_AS(mv.forward(x, mem, Tensor::zeros({6, 4})), doctest::Contains("tgt_pad must be (6, 5)"),
                       Error);
  CHECK_THROWS_WITH_AS(plain.forward(Tensor::zeros({6, 5, 16}), mem, Tensor(), Tensor::zeros({6, 5})),
                       doctest::Contains("mem_pad must be (6, 4)"), Error);
  CHECK_THROWS_WITH_AS(nn::TransformerDecoderLayer({16, 3, 24, 0.0f}, gen),
                       doctest::Contains("heads dividing dim"), Error);
}

TEST_CASE("decoder layers: dropout in training mode (blocks, FFN, attention probabilities), none in eval") {
  const nn::DecoderLayerConfig cfg{8, 2, 12, 0.25f}, no_drop{8, 2, 12, 0.0f};
  auto dgen = std::make_shared<Generator>(42);
  Generator g1(3), g2(3);
  nn::MVTransformerDecoderLayer layer(cfg, g1, dgen), plain(no_drop, g2);
  {  // the same parameters in both (g1 and g2 drew the same), and a live view-attention block
    NoGradGuard ng;
    Generator g(4);
    for (auto& [name, p] : layer.named_parameters()) {
      Tensor q = plain.parameter(name);
      if (name == "mv_linear.weight") p.copy_(randn(p.shape(), g) * 0.3f);
      q.copy_(p);
    }
  }
  const int64_t B = 1, V = 3, L = 4, M = 3;
  Generator gx(5);
  const Tensor x = randn({B, V, L, 8}, gx), mem = randn({B * V, M, 8}, gx);
  layer.eval();
  CHECK(layer.forward(x, mem).to_vector() == plain.forward(x, mem).to_vector());
  layer.train();
  dgen->set_state(42, 0);
  const Tensor a = layer.forward(x, mem);
  dgen->set_state(42, 0);
  const Tensor b = layer.forward(x, mem);
  CHECK(a.to_vector() == b.to_vector());
  CHECK(a.to_vector() != plain.forward(x, mem).to_vector());
  CHECK(layer.forward(x, mem).to_vector() != a.to_vector());  // the stream moved on: new masks

  // Gradients through every dropout, with the masks fixed by re-seeding the stream inside f.
  std::vector<Tensor> inputs = {testing::randn_leaf({B, V, L, 8}, 21),
                                testing::randn_leaf({B * V, M, 8}, 22)};
  for (auto& [name, p] : layer.named_parameters()) inputs.push_back(p);
  testing::GradCheckOptions opt;
  opt.samples = 12;
  opt.eps = 3e-3f;
  const auto r = testing::check_gradients(
      "MVTransformerDecoderLayer, dropout 0.25",
      [&](const std::vector<Tensor>& in) {
        dgen->set_state(42, 0);
        return layer.forward(in[0], in[1]);
      },
      inputs, opt);
  CHECK_MESSAGE(r.ok, r.message);
}
