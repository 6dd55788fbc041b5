// The gradient-check harness rejects a wrong backward; the backwards that keep less for backward
// (layer_norm from its output, gelu_linear, linear with a frozen weight) give the same gradients and
// keep what they say. Every op's plain gradient check is a case of the op table (test_ops_table.cpp).
#include <doctest/doctest.h>

#include <functional>

#include "tensor/autograd.h"
#include "tensor/memory.h"
#include "tensor/ops.h"
#include "tensor/rng.h"
#include "tests/gradcheck.h"

using namespace m23;
using m23::testing::check_gradients;
using m23::testing::GradCheckOptions;
using m23::testing::randn_leaf;
using V = std::vector<Tensor>;

namespace {

void expect_ok(const std::string& name, const m23::testing::Fn& f, const V& in, GradCheckOptions opt = {}) {
  const auto r = check_gradients(name, f, in, opt);
  CHECK_MESSAGE(r.ok, r.message);
  CHECK(r.checked > 0);
}

// An op with a deliberately wrong backward (10% too large): the harness must reject it.
struct BrokenSquareNode final : Node {
  Saved x;
  const char* name() const override { return "broken_square"; }
  void backward(const Tensor& g) override { accumulate(0, mul(mul(g, x.get("broken_square")), 2.2f)); }
};
Tensor broken_square(const Tensor& x) {
  auto node = make_node<BrokenSquareNode>({&x});
  Tensor y = square(x.detach());
  if (node) {
    node->x = x;
    attach(y, node);
  }
  return y;
}

}  // namespace

TEST_CASE("gradcheck catches a wrong backward and names op, input and element") {
  const Tensor x = randn_leaf({3, 4}, 1);
  const auto r = check_gradients("broken_square", [](const V& v) { return broken_square(v[0]); }, {x});
  CHECK_FALSE(r.ok);
  CHECK(r.message.find("broken_square") != std::string::npos);
  CHECK(r.message.find("input 0") != std::string::npos);
  CHECK(r.message.find("analytic") != std::string::npos);
  // ... while the correct op passes.
  expect_ok("square", [](const V& v) { return square(v[0]); }, {x});
}

// ---- backwards that keep less for backward (tensor/ops_nn.cpp, tensor/ops_matmul.cpp) ----

namespace {

// Bytes the graph of f keeps alive: the allocator's in-use bytes with f's output alive, minus
// before, minus the output itself.
size_t kept_bytes(const std::function<Tensor()>& f) {
  const size_t before = memory::stats().in_use;
  const Tensor y = f();
  return memory::stats().in_use - before - y.numel() * sizeof(float);
}

}  // namespace

TEST_CASE("gradcheck: layer_norm from its output (invertible weights) and from its input") {
  const Tensor x = randn_leaf({3, 4, 6}, 90, 2.0f);
  Generator g(91);
  Tensor w = add(rand({6}, g), 0.5f), b = mul(randn({6}, g), 0.5f);  // |b| < 64 |w|: from the output
  w.requires_grad_(true);
  b.requires_grad_(true);
  // A zero weight (not invertible) and a bias 100x its weight: both keep the input instead.
  Tensor w0 = w.detach().clone(), b0 = b.detach().clone();
  w0.data()[2] = 0.0f;
  b0.data()[4] = 100.0f * w0.data()[4];
  w0.requires_grad_(true);
  b0.requires_grad_(true);
  expect_ok("layer_norm_zero_weight", [](const V& v) { return layer_norm(v[0], v[1], v[2]); }, {x, w0, b0});

  // Both forms give the same gradients (to rounding): the bias shifts the output but no gradient,
  // so the same weights with one bias entry 100x its weight (the input form) must agree.
  auto grads = [&](const Tensor& bb) {
    Tensor xi = x.detach().clone(), wi = w.detach().clone(), bi = bb.detach().clone();
    xi.requires_grad_(true);
    wi.requires_grad_(true);
    bi.requires_grad_(true);
    Generator gr(93);
    const Tensor r = randn({3, 4, 6}, gr);
    sum(mul(layer_norm(xi, wi, bi), r)).backward();
    return V{xi.grad(), wi.grad(), bi.grad()};
  };
  Tensor b_big = b.detach().clone();
  b_big.data()[0] = 100.0f * w.detach().data()[0];
  const V from_out = grads(b), from_in = grads(b_big);
  for (size_t k = 0; k < 3; ++k) {
    const std::vector<float> o = from_out[k].to_vector(), i = from_in[k].to_vector();
    REQUIRE(o.size() == i.size());
    for (size_t e = 0; e < o.size(); ++e) CHECK(o[e] == doctest::Approx(i[e]).epsilon(1e-4));
  }

  // The output form keeps no buffer of its own when the next op keeps the output anyway.
  const Tensor xa = randn_leaf({64, 256}, 94);
  Tensor wa = Tensor::ones({256}), ba = Tensor::zeros({256});
  wa.requires_grad_(true);
  const size_t kept = kept_bytes([&] { return layer_norm(add(xa, xa), wa, ba); });
  CHECK(kept < 64 * 256 * sizeof(float));  // the sum x + x is not kept (only mean/rstd, 256 B each)
}

TEST_CASE("gradcheck: gelu_linear is linear(gelu(h)) and keeps only h") {
  const Tensor h = randn_leaf({2, 5, 6}, 100), w = randn_leaf({4, 6}, 101), b = randn_leaf({4}, 102);

  // The same numbers as the two ops, forward and backward, bit for bit.
  auto run = [&](bool fused) {
    V in;
    for (const Tensor& t : {h, w, b}) {
      Tensor c = t.detach().clone();
      c.requires_grad_(true);
      in.push_back(c);
    }
    Generator gr(104);
    const Tensor r = randn({2, 5, 4}, gr);
    const Tensor y = fused ? gelu_linear(in[0], in[1], in[2]) : linear(gelu(in[0]), in[1], in[2]);
    sum(mul(y, r)).backward();
    return V{y.detach(), in[0].grad(), in[1].grad(), in[2].grad()};
  };
  const V a = run(true), u = run(false);
  for (size_t k = 0; k < a.size(); ++k) {
    REQUIRE(a[k].shape() == u[k].shape());
    CHECK(a[k].to_vector() == u[k].to_vector());
  }

  // A frozen weight: the same input gradient, no weight gradient.
  Tensor hf = h.detach().clone(), wf = w.detach().clone(), bf = b.detach().clone();
  hf.requires_grad_(true);
  Generator gr(104);
  const Tensor r = randn({2, 5, 4}, gr);
  sum(mul(gelu_linear(hf, wf, bf), r)).backward();
  CHECK(hf.grad().to_vector() == u[1].to_vector());
  CHECK_FALSE(wf.grad().defined());

  // Kept for backward: h only (the GELU output is not), against both ops' h and GELU(h).
  const Tensor hb = randn_leaf({256, 64}, 105), wb = randn_leaf({32, 64}, 106);
  const size_t one = 256 * 64 * sizeof(float);
  {  // the GEMM's first call at a shape may keep packing buffers: not the graph's
    NoGradGuard ng;
    static_cast<void>(gelu_linear(hb, wb));
  }
  const size_t fused = kept_bytes([&] { return gelu_linear(add(hb, hb), wb); });
  const size_t plain = kept_bytes([&] { return linear(gelu(add(hb, hb)), wb); });
  CHECK(fused <= one + 4096);
  CHECK(plain >= 2 * one);
}

TEST_CASE("linear with a frozen weight: the same input gradient, no weight gradient, input not kept") {
  const Tensor x = randn_leaf({3, 5, 8}, 110), w = randn_leaf({6, 8}, 111), b = randn_leaf({6}, 112);
  Generator gr(113);
  const Tensor r = randn({3, 5, 6}, gr);
  auto input_grad = [&](bool frozen) {
    Tensor xi = x.detach().clone(), wi = w.detach().clone(), bi = b.detach().clone();
    xi.requires_grad_(true);
    wi.requires_grad_(!frozen);
    bi.requires_grad_(!frozen);
    sum(mul(linear(xi, wi, bi), r)).backward();
    CHECK(wi.grad().defined() == !frozen);
    CHECK(bi.grad().defined() == !frozen);
    return xi.grad().to_vector();
  };
  CHECK(input_grad(true) == input_grad(false));
  expect_ok("linear_frozen_weight", [&](const V& v) { return linear(v[0], w.detach(), b.detach()); }, {x});

  const Tensor xb = randn_leaf({256, 64}, 114);
  const Tensor wt = randn_leaf({32, 64}, 115), wfz = wt.detach();
  const size_t one = 256 * 64 * sizeof(float);
  {  // the GEMM's first call at a shape may keep packing buffers: not the graph's
    NoGradGuard ng;
    static_cast<void>(linear(xb, wfz));
  }
  CHECK(kept_bytes([&] { return linear(add(xb, xb), wfz); }) < one);  // x + x is freed
  CHECK(kept_bytes([&] { return linear(add(xb, xb), wt); }) >= one);  // kept for dW
}

TEST_CASE("layer_norm: rows in groups give bitwise the numbers of one row at a time") {
  Generator g(120);
  const Tensor x = add(mul(randn({19, 512}, g), 3.0f), 5.0f);  // 2 groups of 8 and 3 rows alone
  const Tensor w = randn({512}, g), b = randn({512}, g);
  NoGradGuard ng;
  const Tensor all = layer_norm(x, w, b);
  for (int64_t r = 0; r < 19; ++r) {
    const Tensor one = layer_norm(x.slice(0, r, r + 1), w, b);
    CHECK(one.to_vector() == all.slice(0, r, r + 1).contiguous().to_vector());
  }
}
