// AdamW, clip_grad_norm_, EMA and learning-rate schedules, against PyTorch fixtures
// (gen_nn_fixtures.py) where PyTorch has the same thing.
#include <doctest/doctest.h>

#include <cmath>
#include <numbers>

#include "nn/modules/layers.h"
#include "nn/modules/optim.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/threads.h"
#include "tests/nn_test_util.h"

using namespace m23;
using namespace m23::nn;
using m23::testing::expect_close;
using m23::testing::fixture;

namespace {

AdamWOptions fixture_options() {
  const auto h = m23::testing::Fixture("nn", "adamw").array("hyper").to_double();
  REQUIRE(h.size() == 5);
  return AdamWOptions{h[0], h[1], h[2], h[3], h[4]};
}

std::vector<std::pair<std::string, Tensor>> fixture_params() {
  std::vector<std::pair<std::string, Tensor>> ps;
  for (int i = 0; i < 3; ++i) {
    Tensor p = fixture("adamw", fmt::format("p{}", i));
    p.requires_grad_();
    ps.emplace_back(fmt::format("p{}", i), p);
  }
  return ps;
}

// Sets the fixture's gradients of step k (p2 has none at step 1).
void set_fixture_grads(std::vector<std::pair<std::string, Tensor>>& ps, int k) {
  for (int i = 0; i < 3; ++i) {
    ps[static_cast<size_t>(i)].second.zero_grad();
    if (k == 1 && i == 2) continue;
    ps[static_cast<size_t>(i)].second.set_grad(fixture("adamw", fmt::format("g{}_{}", k, i)));
  }
}

}  // namespace

TEST_CASE("AdamW: three steps equal torch.optim.AdamW (weight decay, a skipped parameter, eps)") {
  auto ps = fixture_params();
  AdamW opt(ps, fixture_options());
  for (int k = 0; k < 3; ++k) {
    set_fixture_grads(ps, k);
    opt.step();
    for (int i = 0; i < 3; ++i)
      expect_close(ps[static_cast<size_t>(i)].second, fixture("adamw", fmt::format("after{}_p{}", k, i)),
                   fmt::format("p{} after step {}", i, k), 1e-7, 1e-6);
  }
  for (int i = 0; i < 3; ++i) {
    const AdamState& s = opt.state().at(fmt::format("p{}", i));
    CHECK(s.step == m23::testing::fixture_int("adamw", fmt::format("step_{}", i))[0]);
    expect_close(s.exp_avg, fixture("adamw", fmt::format("exp_avg_{}", i)), "exp_avg", 1e-9, 5e-6);
    expect_close(s.exp_avg_sq, fixture("adamw", fmt::format("exp_avg_sq_{}", i)), "exp_avg_sq", 1e-12, 5e-6);
  }
  CHECK(opt.state().at("p2").step == 2);
}

TEST_CASE("AdamW: exported state resumes exactly; bad state is refused") {
  auto ps = fixture_params();
  AdamW opt(ps, fixture_options());
  for (int k = 0; k < 2; ++k) {
    set_fixture_grads(ps, k);
    opt.step();
  }
  const auto saved = opt.state();
  // A fresh optimizer on the same parameters, given the exported state, takes the third step.
  AdamW resumed(ps, fixture_options());
  resumed.load_state(saved);
  set_fixture_grads(ps, 2);
  resumed.step();
  for (int i = 0; i < 3; ++i)
    expect_close(ps[static_cast<size_t>(i)].second, fixture("adamw", fmt::format("after2_p{}", i)),
                 fmt::format("resumed p{}", i), 1e-7, 1e-6);
  // load_state deep-copies: stepping did not change the exported tensors.
  CHECK(saved.at("p0").step == 2);
  CHECK(!m23::testing::same_values(saved.at("p0").exp_avg, resumed.state().at("p0").exp_avg));

  auto bad = saved;
  bad["nope"] = saved.at("p0");
  CHECK_ERROR(resumed.load_state(bad), "'nope'", "not a parameter");
  bad = saved;
  bad["p1"].exp_avg = Tensor::zeros({4});
  CHECK_ERROR(resumed.load_state(bad), "exp_avg of 'p1'", "(4)", "(5)");
  bad = saved;
  bad["p1"].step = 0;
  CHECK_ERROR(resumed.load_state(bad), "'p1'", "step 0");
  CHECK_ERROR(AdamW({{"a", Tensor::zeros({2})}, {"a", Tensor::zeros({2})}}), "'a' given twice");
}

TEST_CASE("AdamW: frozen parameters and parameters without a gradient are skipped") {
  Generator gen(31);
  Linear lin(3, 2, gen);
  AdamW opt(lin, AdamWOptions{.lr = 0.1, .weight_decay = 0.5});
  const Tensor w0 = lin.weight().clone(), b0 = lin.bias().clone();
  opt.step();  // no gradients at all: nothing changes, not even by weight decay
  CHECK(m23::testing::same_values(lin.weight(), w0));
  CHECK(opt.state().empty());

  lin.set_parameter_trainable("bias", false);
  Generator g2(32);
  sum(lin.forward(randn({4, 3}, g2))).backward();
  CHECK(!lin.bias().grad().defined());
  opt.step();
  CHECK(!m23::testing::same_values(lin.weight(), w0));
  CHECK(m23::testing::same_values(lin.bias(), b0));
  CHECK(opt.state().size() == 1);
  CHECK(opt.state().contains("weight"));
  // A gradient left on a parameter frozen by requires_grad_(false) directly is not applied either.
  Tensor b = lin.bias();
  b.set_grad(Tensor::ones({2}));
  opt.step();
  CHECK(m23::testing::same_values(lin.bias(), b0));
  opt.zero_grad();
  CHECK(!lin.weight().grad().defined());
}

TEST_CASE("clip_grad_norm_: equals torch.nn.utils.clip_grad_norm_") {
  std::vector<Tensor> ps;
  for (int i = 0; i < 3; ++i) {
    Tensor p = Tensor::zeros(fixture("clip", fmt::format("g{}", i)).shape());
    p.requires_grad_();
    p.set_grad(fixture("clip", fmt::format("g{}", i)));
    ps.push_back(p);
  }
  Tensor no_grad = Tensor::zeros({3});
  no_grad.requires_grad_();
  ps.push_back(no_grad);  // skipped
  const double total = clip_grad_norm_(ps, fixture("clip", "max_norm").item());
  CHECK(total == doctest::Approx(fixture("clip", "total_norm").item()).epsilon(1e-6));
  for (int i = 0; i < 3; ++i)
    expect_close(ps[static_cast<size_t>(i)].grad(), fixture("clip", fmt::format("clipped{}", i)),
                 fmt::format("clipped {}", i), 1e-7, 1e-6);
  // Below the limit the gradients are left as they are (coefficient clamped to 1).
  const Tensor before = ps[0].grad().clone();
  const double again = clip_grad_norm_(ps, 100.0);
  CHECK(again == doctest::Approx(0.5).epsilon(1e-5));
  expect_close(ps[0].grad(), before, "unclipped", 0, 1e-6);
  CHECK(clip_grad_norm_(std::vector<Tensor>{no_grad}, 1.0) == 0.0);
}

TEST_CASE("training an MLP for three steps (MSE, clipping, AdamW) matches PyTorch") {
  Generator gen(33);
  MLP model(3, 4, 2, gen, Activation::SiLU);
  {
    NoGradGuard ng;
    for (auto [n, p] : model.named_parameters()) {
      std::string key = n;
      key[1] = '_';
      p.copy_(fixture("train_mlp", "init_" + key));
    }
  }
  const Tensor x = fixture("train_mlp", "x"), y = fixture("train_mlp", "y");
  AdamW opt(model, AdamWOptions{.lr = 1e-2, .weight_decay = 1e-2});
  for (int k = 0; k < 3; ++k) {
    model.zero_grad();
    Tensor loss = masked_mse(model.forward(x), y);
    CHECK(loss.item() ==
          doctest::Approx(fixture("train_mlp", fmt::format("loss{}", k)).item()).epsilon(1e-5));
    loss.backward();
    clip_grad_norm_(model, 0.5);
    opt.step();
  }
  for (const auto& [n, p] : model.named_parameters()) {
    std::string key = n;
    key[1] = '_';
    expect_close(p, fixture("train_mlp", "final_" + key), "final " + n, 1e-6, 1e-5);
  }
}

TEST_CASE("EMA: ema = decay * ema + (1 - decay) * w; copy_to; frozen excluded by default") {
  Generator gen(34);
  Linear lin(2, 2, gen);
  lin.set_parameter_trainable("bias", false);
  EMA ema(lin, 0.9);
  CHECK(ema.shadow().size() == 1);
  CHECK(EMA(lin, 0.9, /*include_frozen=*/true).shadow().size() == 2);
  const float w0 = lin.weight().at({0, 1});
  {
    NoGradGuard ng;
    Tensor w = lin.weight();
    w.fill_(1.0f);
  }
  ema.update(lin);
  ema.update(lin);
  // ema = 0.81 w0 + 0.19 * 1
  CHECK(ema.shadow().at("weight").at({0, 1}) == doctest::Approx(0.81 * w0 + 0.19).epsilon(1e-6));
  ema.copy_to(lin);
  CHECK(lin.weight().at({0, 1}) == doctest::Approx(0.81 * w0 + 0.19).epsilon(1e-6));
  // A step's own decay (a warm-up): 0.5 * ema + 0.5 * w.
  const float e0 = ema.shadow().at("weight").at({0, 1});
  {
    NoGradGuard ng;
    Tensor w = lin.weight();
    w.fill_(1.0f);
  }
  ema.update(lin, 0.5);
  CHECK(ema.shadow().at("weight").at({0, 1}) == doctest::Approx(0.5 * e0 + 0.5).epsilon(1e-6));
  CHECK_ERROR(ema.update(lin, 1.2), "decay must be in [0, 1]");
  CHECK_ERROR(EMA(lin, 1.5), "decay 1.5");
  CHECK_ERROR(ema.load_shadow({{"weight", Tensor::zeros({3})}}), "'weight'", "(3)");
}

TEST_CASE("learning-rate schedules: linear warm-up and cosine decay") {
  CHECK(warmup_lr(0, 1e-3, 10) == doctest::Approx(1e-4));
  CHECK(warmup_lr(4, 1e-3, 10) == doctest::Approx(5e-4));
  CHECK(warmup_lr(9, 1e-3, 10) == doctest::Approx(1e-3));
  CHECK(warmup_lr(500, 1e-3, 10) == doctest::Approx(1e-3));
  CHECK(warmup_lr(0, 1e-3, 0) == doctest::Approx(1e-3));

  // warm-up 10, decay to 1e-5 over steps 10..110
  CHECK(cosine_lr(4, 1e-3, 10, 110, 1e-5) == doctest::Approx(5e-4));
  CHECK(cosine_lr(10, 1e-3, 10, 110, 1e-5) == doctest::Approx(1e-3));
  CHECK(cosine_lr(60, 1e-3, 10, 110, 1e-5) == doctest::Approx(1e-5 + (1e-3 - 1e-5) * 0.5));
  CHECK(cosine_lr(35, 1e-3, 10, 110, 1e-5) ==
        doctest::Approx(1e-5 + (1e-3 - 1e-5) * 0.5 * (1 + std::cos(std::numbers::pi * 0.25))));
  CHECK(cosine_lr(110, 1e-3, 10, 110, 1e-5) == doctest::Approx(1e-5));
  CHECK(cosine_lr(10000, 1e-3, 10, 110, 1e-5) == doctest::Approx(1e-5));
  // Monotone after the warm-up.
  for (int64_t s = 10; s < 110; ++s) CHECK(cosine_lr(s + 1, 1e-3, 10, 110) <= cosine_lr(s, 1e-3, 10, 110));
  CHECK_ERROR(cosine_lr(0, 1e-3, 10, 10), "total_steps > warmup_steps");

  AdamW opt({{"w", Tensor::zeros({1})}});
  opt.set_lr(cosine_lr(35, 1e-3, 10, 110));
  CHECK(opt.lr() == doctest::Approx(cosine_lr(35, 1e-3, 10, 110)));
  CHECK_ERROR(opt.set_lr(-1.0), "learning rate");
}

TEST_CASE("AdamW, clip_grad_norm_ and EMA give the same bits on 1 and 2 threads") {
  auto run = [](int threads) {
    const int saved = num_threads();
    set_num_threads(threads);
    Generator g(41);
    Tensor p = randn({300000}, g);
    p.requires_grad_();
    p.set_grad(randn({300000}, g));
    Module holder("Holder");
    holder.register_parameter("p", p);
    EMA ema(holder, 0.9);
    AdamW opt(holder);
    const double norm = clip_grad_norm_(holder, 0.1);
    opt.step();
    ema.update(holder);
    set_num_threads(saved);
    return std::make_tuple(norm, p.to_vector(), ema.shadow().at("p").to_vector());
  };
  const auto a = run(1), b = run(2);
  CHECK(std::get<0>(a) == std::get<0>(b));
  CHECK(std::get<1>(a) == std::get<1>(b));
  CHECK(std::get<2>(a) == std::get<2>(b));
  CHECK(std::get<0>(a) > 100.0);  // sqrt(300000) ~ 548: really clipped
}
