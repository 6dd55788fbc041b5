// Sequence layers and the T2M evaluator (nn/recurrent.h, nn/t2m_evaluator.h): leaky_relu, Conv1d, GRU
// (uni- and bidirectional, unsorted unequal lengths, h0; the fused recurrence against the composed
// one) and the evaluator's three encoders and contrastive loss against PyTorch (forward and every
// gradient, fixtures from tests/fixtures/gen_t2m_fixtures.py), finite-difference checks, parameter
// names, init, errors.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <tuple>
#include <vector>

#include "gradcheck.h"
#include "nn/kernels/gru.h"
#include "nn/models/t2m_evaluator.h"
#include "nn/modules/conv1d.h"
#include "nn/modules/layers.h"
#include "nn/modules/recurrent.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tests/check_close.h"
#include "tests/fixture.h"
#include "tests/nn_test_util.h"

using namespace m23;
using m23::testing::check_gradients;
using m23::testing::error_of;
using m23::testing::GradCheckOptions;
using m23::testing::randn_leaf;
using V = std::vector<Tensor>;

namespace {

Tensor fixture(const std::string& c, const std::string& key) { return m23::testing::Fixture("t2m", c)(key); }

std::vector<int64_t> fixture_int(const std::string& c, const std::string& key) {
  return m23::testing::Fixture("t2m", c).ints(key);
}

Tensor leaf(const Tensor& t) {
  Tensor r = t.clone();
  r.requires_grad_(true);
  return r;
}

void close(const Tensor& got, const Tensor& want, const std::string& what, double atol = 2e-5,
           double rtol = 1e-4) {
  m23::testing::expect_close(got, want, what, atol, rtol);
}

// Loads every parameter of `m` from "param.<name>" (the module must have exactly the fixture's
// parameters); returns the names.
std::vector<std::string> load_params(nn::Module& m, const std::string& c) {
  std::vector<std::string> names;
  NoGradGuard ng;
  for (auto& [name, p] : m.named_parameters()) {
    const Tensor src = fixture(c, "param." + name);
    REQUIRE_MESSAGE(src.shape() == p.shape(), name, ": m23 ", p.shape().str(), ", torch ", src.shape().str());
    Tensor dst = p;
    dst.copy_(src);
    names.push_back(name);
  }
  size_t files = 0;
  for (const std::string& key : m23::testing::Fixture("t2m", c).keys())
    if (key.rfind("param.", 0) == 0) ++files;
  CHECK_MESSAGE(files == names.size(), c, ": ", files, " torch parameters, m23 has ", names.size());
  return names;
}

void check_param_grads(nn::Module& m, const std::string& c, double atol = 2e-5, double rtol = 1e-4) {
  for (auto& [name, p] : m.named_parameters())
    close(p.grad(), fixture(c, "grad." + name), c + " grad." + name, atol, rtol);
}

void expect_ok(const std::string& name, const m23::testing::Fn& f, const V& in, GradCheckOptions opt = {}) {
  const auto r = check_gradients(name, f, in, opt);
  CHECK_MESSAGE(r.ok, r.message);
  CHECK(r.checked > 0);
}

// The evaluator of the fixture: MovementConvEncoder(6, 8, 7), MotionEncoderBiGRUCo(7, 6, 4),
// TextEncoderBiGRUCo(6, 3, 5, 4).
nn::T2MEvaluatorConfig fixture_config() {
  nn::T2MEvaluatorConfig c;
  c.dim_pose = 10;
  c.movement_hidden = 8;
  c.movement_latent = 7;
  c.motion_hidden = 6;
  c.text_word = 6;
  c.text_pos = 3;
  c.text_hidden = 5;
  c.coemb = 4;
  return c;
}

}  // namespace

TEST_CASE("leaky_relu: values, module (its gradient: the op table)") {
  const Tensor x = Tensor::from_vector({4}, {-2.0f, -0.5f, 0.25f, 3.0f});
  CHECK(leaky_relu(x, 0.2f).to_vector() == std::vector<float>{-0.4f, -0.1f, 0.25f, 3.0f});
  nn::LeakyReLU m(0.2f);
  CHECK(m(x).to_vector() == leaky_relu(x, 0.2f).to_vector());
}

TEST_CASE("Conv1d: PyTorch parity (stride 2 padding 1, stride 1 no padding)") {
  Generator gen(1);
  for (const auto& [c, conv] :
       {std::pair{std::string("conv"), std::make_shared<nn::Conv1d>(5, 6, 4, gen, 2, 1)},
        std::pair{std::string("conv_s1"), std::make_shared<nn::Conv1d>(3, 4, 3, gen)}}) {
    CAPTURE(c);
    const auto names = load_params(*conv, c);
    CHECK(names == std::vector<std::string>{"weight", "bias"});
    const Tensor x = leaf(fixture(c, "x"));
    const Tensor y = conv->forward(x);
    close(y, fixture(c, "out"), c + " out");
    sum(mul(y, fixture(c, "R"))).backward();
    close(x.grad(), fixture(c, "grad_x"), c + " grad_x");
    check_param_grads(*conv, c);
  }
}

TEST_CASE("Conv1d: finite differences, shapes, errors") {
  Generator gen(2);
  nn::Conv1d conv(3, 4, 4, gen, 2, 1);
  CHECK(conv.weight().shape() == Shape{4, 3, 4});
  CHECK(conv.output_length(196) == 98);
  CHECK(conv.output_length(7) == 3);
  expect_ok("conv1d", [&](const V& v) { return conv.forward(v[0]); }, {randn_leaf({2, 7, 3}, 3)});
  const Tensor x = randn_leaf({2, 7, 3}, 4);
  expect_ok("conv1d(weight, bias)", [&](const V&) { return conv.forward(x); }, {conv.weight(), conv.bias()});
  const std::string e1 = error_of([&] { conv.forward(Tensor::zeros({2, 7, 5})); });
  CHECK(e1.find("Conv1d(3 -> 4, k=4, s=2, p=1)") != std::string::npos);
  CHECK(e1.find("(B, T, 3)") != std::string::npos);
  const std::string e2 = error_of([&] { conv.forward(Tensor::zeros({2, 1, 3})); });
  CHECK(e2.find("shorter than the kernel") != std::string::npos);
}

TEST_CASE("GRU: PyTorch parity, bidirectional with h0 and unidirectional, unsorted lengths") {
  Generator gen(5);
  for (const std::string c : {"gru_bi", "gru_uni"}) {
    CAPTURE(c);
    const bool bi = c == "gru_bi";
    nn::GRU gru(bi ? 4 : 3, bi ? 5 : 4, gen, bi);
    const auto names = load_params(gru, c);
    std::vector<std::string> want = {"weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"};
    if (bi)
      for (const char* n : {"weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"})
        want.push_back(std::string(n) + "_reverse");
    CHECK(names == want);
    const Tensor x = leaf(fixture(c, "x"));
    const Tensor h0 = bi ? leaf(fixture(c, "h0")) : Tensor();
    const auto lengths = fixture_int(c, "lengths");
    const nn::GRUOutput o = gru.forward(x, lengths, h0);
    close(o.output, fixture(c, "out"), c + " output");
    close(o.h_n, fixture(c, "h_n"), c + " h_n");
    add(sum(mul(o.output, fixture(c, "R"))), sum(mul(o.h_n, fixture(c, "Rh")))).backward();
    close(x.grad(), fixture(c, "grad_x"), c + " grad_x");
    if (bi) close(h0.grad(), fixture(c, "grad_h0"), c + " grad_h0");
    check_param_grads(gru, c);
  }
}

TEST_CASE("GRU: finite differences (uni and bi, lengths incl. 1, h0)") {
  Generator gen(6);
  const std::vector<int64_t> lengths = {3, 1, 5, 2};
  for (const bool bi : {false, true}) {
    CAPTURE(bi);
    nn::GRU gru(3, 4, gen, bi);
    const int64_t D = bi ? 2 : 1;
    auto both = [&](const nn::GRUOutput& o) { return concat({o.output.flatten(), o.h_n.flatten()}, 0); };
    const Tensor x = randn_leaf({4, 5, 3}, 7), h0 = randn_leaf({D, 4, 4}, 8, 0.5f);
    expect_ok("gru(x, h0)", [&](const V& v) { return both(gru.forward(v[0], lengths, v[1])); }, {x, h0});
    expect_ok("gru(x) without h0", [&](const V& v) { return both(gru.forward(v[0], lengths)); }, {x});
    V params = gru.parameters();
    expect_ok(
        "gru(parameters)", [&](const V&) { return both(gru.forward(x.detach(), lengths, h0.detach())); },
        params);
  }
}

TEST_CASE("gru_direction (fused) matches gru_direction_composed: forward and every gradient") {
  // Small, and wide enough (B * H >= 16384) for the threaded gate loops.
  for (const auto& [B, T, H] : {std::tuple<int64_t, int64_t, int64_t>{3, 5, 5}, {17, 4, 1024}}) {
    for (const bool reverse : {false, true}) {
      CAPTURE(B);
      CAPTURE(reverse);
      std::vector<int64_t> lengths(static_cast<size_t>(B));
      for (int64_t b = 0; b < B; ++b) lengths[static_cast<size_t>(b)] = 1 + (b * 3 + 1) % T;
      const Tensor gx = randn_leaf({B, T, 3 * H}, 21), h0 = randn_leaf({B, H}, 22, 0.5f);
      const Tensor w = randn_leaf({3 * H, H}, 23, 1.0f / std::sqrt(static_cast<float>(H))),
                   bias = randn_leaf({3 * H}, 24, 0.3f);
      const Tensor R = randn_leaf({B, T + 1, H}, 25).detach();
      V grads[2];
      Tensor outs[2];
      for (int k = 0; k < 2; ++k) {
        for (Tensor t : {gx, h0, w, bias}) t.zero_grad();
        outs[k] = k == 0 ? nn::detail::gru_direction(gx, h0, w, bias, lengths, reverse)
                         : nn::detail::gru_direction_composed(gx, h0, w, bias, lengths, reverse);
        sum(mul(outs[k], R)).backward();
        grads[k] = {gx.grad(), h0.grad(), w.grad(), bias.grad()};
      }
      close(outs[0], outs[1], "states", 1e-6, 1e-5);
      const char* names[] = {"grad gx", "grad h_init", "grad w_hh", "grad b_hh"};
      for (int i = 0; i < 4; ++i) close(grads[0][i], grads[1][i], names[i], 1e-5, 1e-4);
    }
  }
  const std::string e = error_of([] {
    nn::detail::gru_direction(Tensor::zeros({2, 3, 6}), Tensor::zeros({2, 2}), Tensor::zeros({6, 2}),
                              Tensor::zeros({6}), std::vector<int64_t>{3, 4}, false);
  });
  CHECK(e.find("gru_direction: length 4 of sample 1 is outside [1, T = 3]") != std::string::npos);
}

TEST_CASE("GRU: semantics — padding is ignored, output zero past each length, h_n per sample") {
  Generator gen(9);
  nn::GRU gru(3, 4, gen, true);
  const Tensor x = randn_leaf({2, 6, 3}, 10);
  const std::vector<int64_t> lengths = {6, 3};
  const nn::GRUOutput o = gru.forward(x, lengths);
  CHECK(o.output.shape() == Shape{2, 6, 8});
  CHECK(o.h_n.shape() == Shape{2, 2, 4});
  // Sample 1 alone, truncated to its 3 steps: the same states.
  const std::vector<int64_t> three = {3};
  const nn::GRUOutput a = gru.forward(x.slice(0, 1, 2).slice(1, 0, 3), three);
  close(o.output.slice(0, 1, 2).slice(1, 0, 3), a.output, "sample 1 output", 1e-6, 1e-5);
  close(o.h_n.slice(1, 1, 2), a.h_n, "sample 1 h_n", 1e-6, 1e-5);
  CHECK(sum(abs(o.output.slice(0, 1, 2).slice(1, 3, 6))).item() == 0.0f);
  // The forward direction's final state is its output at length - 1; the reverse one's, at t = 0.
  close(o.h_n.select(0, 0).select(0, 1), o.output.select(0, 1).select(0, 2).slice(0, 0, 4), "forward h_n");
  close(o.h_n.select(0, 1).select(0, 1), o.output.select(0, 1).select(0, 0).slice(0, 4, 8), "reverse h_n");

  const std::string e1 = error_of([&] { gru.forward(x, std::vector<int64_t>{6, 0}); });
  CHECK(e1.find("length 0 of sample 1 is outside [1, T = 6]") != std::string::npos);
  const std::string e2 = error_of([&] { gru.forward(x, std::vector<int64_t>{6}); });
  CHECK(e2.find("1 lengths for a batch of 2") != std::string::npos);
  const std::string e3 = error_of([&] { gru.forward(x, lengths, Tensor::zeros({1, 2, 4})); });
  CHECK(e3.find("h0 (1, 2, 4) must be (2, 2, 4)") != std::string::npos);
  const std::string e4 = error_of([&] { gru.forward(Tensor::zeros({2, 6, 5}), lengths); });
  CHECK(e4.find("GRU(3 -> 4, bidirectional)") != std::string::npos);
}

TEST_CASE("T2MEvaluator: PyTorch parity of the three encoders (eval mode), by parameter name") {
  Generator gen(12);
  nn::T2MEvaluator ev(fixture_config(), gen);
  ev.eval();
  const std::string c = "evaluator";
  const auto names = load_params(ev, c);
  CHECK(names.size() == 42);
  const Tensor motion = leaf(fixture(c, "motion"));
  const Tensor word = leaf(fixture(c, "word_embs")), pos = leaf(fixture(c, "pos_onehot"));
  const auto m_lens = fixture_int(c, "m_lens"), cap_lens = fixture_int(c, "cap_lens");
  {
    NoGradGuard ng;
    close(ev.movement_encoder().forward(motion), fixture(c, "movements"), "movements");
  }
  const Tensor me = ev.encode_motion(motion, m_lens);
  const Tensor te = ev.encode_text(word, pos, cap_lens);
  close(me, fixture(c, "motion_emb"), "motion_emb");
  close(te, fixture(c, "text_emb"), "text_emb");
  add(sum(mul(me, fixture(c, "Rm"))), sum(mul(te, fixture(c, "Rt")))).backward();
  close(motion.grad(), fixture(c, "grad_motion"), "grad_motion");
  close(word.grad(), fixture(c, "grad_word_embs"), "grad_word_embs");
  close(pos.grad(), fixture(c, "grad_pos_onehot"), "grad_pos_onehot");
  check_param_grads(ev, c);
}

TEST_CASE("T2MEvaluator: original sizes, names and init; tiny config; dropout in training mode; errors") {
  Generator gen(13);
  nn::T2MEvaluator ev(nn::T2MEvaluatorConfig::original(), gen);
  CHECK(ev.config().movement_input() == 259);
  const std::vector<std::pair<std::string, Shape>> some = {
      {"movement_encoder.main.0.weight", {512, 259, 4}},
      {"movement_encoder.main.3.weight", {512, 512, 4}},
      {"movement_encoder.out_net.weight", {512, 512}},
      {"motion_encoder.input_emb.weight", {1024, 512}},
      {"motion_encoder.gru.weight_hh_l0_reverse", {3072, 1024}},
      {"motion_encoder.output_net.0.weight", {1024, 2048}},
      {"motion_encoder.output_net.1.weight", {1024}},
      {"motion_encoder.output_net.3.weight", {512, 1024}},
      {"motion_encoder.hidden", {2, 1, 1024}},
      {"text_encoder.pos_emb.weight", {300, 15}},
      {"text_encoder.input_emb.weight", {512, 300}},
      {"text_encoder.gru.weight_ih_l0", {1536, 512}},
      {"text_encoder.hidden", {2, 1, 512}},
  };
  for (const auto& [name, shape] : some) {
    CAPTURE(name);
    REQUIRE(ev.has_parameter(name));
    CHECK(ev.parameter(name).shape() == shape);
  }
  CHECK(ev.named_parameters().size() == 42);
  auto sd = [](const Tensor& t) {
    const auto v = t.to_vector();
    double s = 0, s2 = 0;
    for (float f : v) s += f, s2 += static_cast<double>(f) * f;
    const double m = s / static_cast<double>(v.size());
    return std::sqrt(s2 / static_cast<double>(v.size()) - m * m);
  };
  // xavier_normal_: std sqrt(2 / (fan_in + fan_out)) with the kernel in the fans; zero biases.
  CHECK(sd(ev.parameter("movement_encoder.main.0.weight")) ==
        doctest::Approx(std::sqrt(2.0 / (771 * 4))).epsilon(0.02));
  CHECK(sd(ev.parameter("motion_encoder.output_net.0.weight")) ==
        doctest::Approx(std::sqrt(2.0 / 3072)).epsilon(0.02));
  CHECK(sum(abs(ev.parameter("text_encoder.pos_emb.bias"))).item() == 0.0f);
  CHECK(sum(abs(ev.parameter("movement_encoder.main.3.bias"))).item() == 0.0f);
  CHECK(sd(ev.parameter("motion_encoder.hidden")) == doctest::Approx(1.0).epsilon(0.1));
  const Tensor whh = ev.parameter("motion_encoder.gru.weight_hh_l0");
  CHECK(max(abs(whh)).item() <= 1.0f / 32.0f);
  CHECK(sd(whh) == doctest::Approx(1.0 / 32.0 / std::sqrt(3.0)).epsilon(0.02));

  Generator g2(14);
  nn::T2MEvaluator tiny(nn::T2MEvaluatorConfig::tiny(), g2);
  const Tensor f = randn_leaf({3, 13, 8}, 15);
  const std::vector<int64_t> lens = {13, 4, 8};
  tiny.eval();
  const Tensor a = tiny.encode_motion(f, lens);
  CHECK(a.shape() == Shape{3, 8});
  CHECK(tiny.encode_motion(f, lens).to_vector() == a.to_vector());  // eval: deterministic
  tiny.train();
  CHECK(tiny.encode_motion(f, lens).to_vector() != a.to_vector());  // dropout active
  tiny.eval();
  Tensor pos = Tensor::zeros({3, 4, 5});
  const Tensor t = tiny.encode_text(randn_leaf({3, 4, 10}, 16), pos, std::vector<int64_t>{4, 1, 2});
  CHECK(t.shape() == Shape{3, 8});

  const std::string e1 = error_of([&] { tiny.encode_motion(f, std::vector<int64_t>{13, 3, 8}); });
  CHECK(e1.find("length 3 of sample 1 is outside [unit_length 4, T = 13]") != std::string::npos);
  const std::string e2 = error_of([&] { tiny.encode_motion(randn_leaf({3, 13, 12}, 1), lens); });
  CHECK(e2.find("must be (B, T, 8)") != std::string::npos);
  const std::string e3 = error_of([&] {
    tiny.encode_text(randn_leaf({3, 4, 10}, 1), Tensor::zeros({3, 5, 5}), lens);
  });
  CHECK(e3.find("TextEncoderBiGRUCo") != std::string::npos);
}

TEST_CASE("T2MEvaluator: finite differences through encode_motion and encode_text (tiny)") {
  Generator gen(17);
  nn::T2MEvaluator ev(nn::T2MEvaluatorConfig::tiny(), gen);
  ev.eval();
  // A smaller step than the default: a leaky_relu kink within 1e-2 of a perturbed pre-activation
  // would make the central difference wrong.
  GradCheckOptions opt;
  opt.eps = 2e-3f;
  const std::vector<int64_t> lens = {12, 5};
  expect_ok(
      "encode_motion", [&](const V& v) { return ev.encode_motion(v[0], lens); }, {randn_leaf({2, 12, 8}, 18)},
      opt);
  const std::vector<int64_t> caps = {3, 1};
  expect_ok(
      "encode_text", [&](const V& v) { return ev.encode_text(v[0], v[1], caps); },
      {randn_leaf({2, 3, 10}, 19), randn_leaf({2, 3, 5}, 20)}, opt);
}

TEST_CASE("contrastive_loss: PyTorch parity and finite differences") {
  const std::string c = "contrastive";
  const Tensor x1 = leaf(fixture(c, "x1")), x2 = leaf(fixture(c, "x2"));
  const Tensor label = fixture(c, "label");
  const Tensor loss = nn::contrastive_loss(x1, x2, label, 10.0f);
  CHECK(loss.ndim() == 0);
  close(loss, fixture(c, "loss").view({}), "loss");
  loss.backward();
  close(x1.grad(), fixture(c, "grad_x1"), "grad_x1");
  close(x2.grad(), fixture(c, "grad_x2"), "grad_x2");
  // Distances 5.7 .. 16.3: both sides of the margin, away from the hinge.
  expect_ok("contrastive_loss", [&](const V& v) { return nn::contrastive_loss(v[0], v[1], label, 10.0f); },
            {leaf(fixture(c, "x1")), leaf(fixture(c, "x2"))});
  const std::string e = error_of([&] { nn::contrastive_loss(x1, x2.slice(0, 0, 3), label); });
  CHECK(e.find("contrastive_loss") != std::string::npos);
}
