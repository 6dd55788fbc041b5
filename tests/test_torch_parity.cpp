// Parity with PyTorch: op compositions against fixtures made by tests/fixtures/gen_fixtures.py
// (Debian's python3-torch; one safetensors file per case, read through tests/fixture.h). Forward
// outputs and the gradients of every input for loss = sum(out * R).
#include <doctest/doctest.h>

#include <cmath>
#include <map>

#include "tensor/ops.h"
#include "tests/check_close.h"
#include "tests/fixture.h"

using namespace m23;

namespace {

struct Case {
  std::string name;
  Tensor load(const std::string& key) const { return m23::testing::Fixture("parity", name)(key); }
  std::vector<int64_t> load_index(const std::string& key) const {
    return m23::testing::Fixture("parity", name).ints(key);
  }
  Tensor leaf(const std::string& key) const {
    Tensor t = load(key);
    t.requires_grad_();
    return t;
  }
};

void expect_close(const Tensor& got, const Tensor& want, const std::string& what, double atol = 1e-5,
                  double rtol = 1e-4) {
  m23::testing::expect_close(got, want, what, atol, rtol);
}

// Runs loss = sum(out * R) backward and compares out and the gradients of `leaves` by name.
void check_case(const Case& c, const Tensor& out, const std::map<std::string, Tensor>& leaves) {
  expect_close(out, c.load("out"), c.name + " out");
  sum(mul(out, c.load("R"))).backward();
  for (const auto& [k, t] : leaves) expect_close(t.grad(), c.load("grad_" + k), c.name + " grad_" + k);
}

}  // namespace

TEST_CASE("parity: linear -> gelu -> linear -> layer_norm") {
  const Case c{"mlp"};
  std::map<std::string, Tensor> p;
  for (const char* k : {"x", "w1", "b1", "w2", "b2", "ln_w", "ln_b"}) p[k] = c.leaf(k);
  const Tensor h = gelu(linear(p["x"], p["w1"], p["b1"]));
  check_case(c, layer_norm(linear(h, p["w2"], p["b2"]), p["ln_w"], p["ln_b"], 1e-5f), p);
}

TEST_CASE("parity: masked scaled dot-product attention") {
  const Case c{"attention"};
  std::map<std::string, Tensor> p;
  for (const char* k : {"q", "k", "v"}) p[k] = c.leaf(k);
  const Tensor mask = c.load("mask");
  Tensor s =
      matmul(p["q"], p["k"].transpose(-2, -1)) * (1.0f / std::sqrt(static_cast<float>(p["q"].size(-1))));
  s = masked_fill(s, mask, -INFINITY);
  check_case(c, matmul(softmax(s, -1), p["v"]), p);
}

TEST_CASE("parity: log_softmax + gather negative log-likelihood") {
  const Case c{"nll"};
  std::map<std::string, Tensor> p{{"logits", c.leaf("logits")}};
  const std::vector<int64_t> target = c.load_index("target");
  const Tensor lp = log_softmax(p["logits"], 1);
  const Tensor picked = gather(lp, 1, {static_cast<int64_t>(target.size()), 1}, target);
  check_case(c, neg(mean(picked)), p);
}

TEST_CASE("parity: elementwise chain with broadcasting and reductions") {
  const Case c{"elementwise"};
  std::map<std::string, Tensor> p;
  for (const char* k : {"a", "b", "c"}) p[k] = c.leaf(k);
  const Tensor &a = p["a"], &b = p["b"], &cc = p["c"];
  Tensor y = pow(sigmoid(a) + 1.0f, b) / sqrt(exp(cc) + 1.0f);
  y = y + tanh(a) * silu(a) - relu(a) * cc + log(b) * square(a);
  check_case(c, stack({max(y, {1}), mean(y, {1}), sum(y * y, {1})}, 0), p);
}

TEST_CASE("parity: masked MSE") {
  const Case c{"masked_mse"};
  std::map<std::string, Tensor> p{{"pred", c.leaf("pred")}, {"target", c.leaf("target")}};
  check_case(c, masked_mse(p["pred"], p["target"], c.load("mask")), p);
}

TEST_CASE("parity: concat, where, strided views, softmax over dim 0, max") {
  const Case c{"shapes"};
  std::map<std::string, Tensor> p{{"a", c.leaf("a")}, {"b", c.leaf("b")}};
  const Tensor &a = p["a"], &b = p["b"];
  const Tensor cat = concat({a, b * 2.0f, a.slice(2, 1, 3)}, 2);
  const Tensor w = where(c.load("cond"), a, neg(b));
  const Tensor pv = cat.permute({2, 0, 1}).slice(0, 1, 6, 2);
  const Tensor s = sum(softmax(pv, 0), {1}, true);
  check_case(c, concat({w.reshape({-1}), s.reshape({-1}), max(cat, {2}).reshape({-1})}, 0), p);
}
