// Gradient checks (central differences) for every differentiable op, including broadcast and
// view inputs, and a check that the harness catches a wrong backward.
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
using m23::testing::randn_leaf_away_from_zero;
using V = std::vector<Tensor>;

namespace {

void expect_ok(const std::string& name, const m23::testing::Fn& f, const V& in, GradCheckOptions opt = {}) {
  const auto r = check_gradients(name, f, in, opt);
  CHECK_MESSAGE(r.ok, r.message);
  CHECK(r.checked > 0);
}

Tensor positive_leaf(const Shape& s, uint64_t seed, float lo = 0.5f) {
  Generator g(seed);
  Tensor t = add(rand(s, g), lo);
  t.requires_grad_(true);
  return t;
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

TEST_CASE("gradcheck: unary ops") {
  const Tensor x = randn_leaf({4, 5}, 2);
  const Tensor xp = positive_leaf({4, 5}, 3);
  const Tensor xk = randn_leaf_away_from_zero({4, 5}, 4, 0.05f);
  expect_ok("neg", [](const V& v) { return neg(v[0]); }, {x});
  expect_ok("exp", [](const V& v) { return exp(v[0]); }, {x});
  expect_ok("log", [](const V& v) { return log(v[0]); }, {xp});
  expect_ok("sqrt", [](const V& v) { return sqrt(v[0]); }, {xp});
  expect_ok("rsqrt", [](const V& v) { return rsqrt(v[0]); }, {xp});
  expect_ok("abs", [](const V& v) { return abs(v[0]); }, {xk});
  expect_ok("square", [](const V& v) { return square(v[0]); }, {x});
  expect_ok("sin", [](const V& v) { return sin(v[0]); }, {x});
  expect_ok("cos", [](const V& v) { return cos(v[0]); }, {x});
  expect_ok("tanh", [](const V& v) { return tanh(v[0]); }, {x});
  expect_ok("sigmoid", [](const V& v) { return sigmoid(v[0]); }, {x});
  expect_ok("relu", [](const V& v) { return relu(v[0]); }, {xk});
  expect_ok("gelu", [](const V& v) { return gelu(v[0]); }, {x});
  expect_ok("silu", [](const V& v) { return silu(v[0]); }, {x});
  expect_ok("pow_scalar", [](const V& v) { return pow(v[0], 2.5f); }, {xp});
  expect_ok("pow_scalar_int", [](const V& v) { return pow(v[0], 3.0f); }, {x});
  expect_ok("mul_scalar", [](const V& v) { return v[0] * 3.0f; }, {x});
  expect_ok("add_scalar", [](const V& v) { return v[0] + 3.0f; }, {x});
  expect_ok("rsub", [](const V& v) { return 1.0f - v[0]; }, {x});
  expect_ok("rdiv", [](const V& v) { return 2.0f / v[0]; }, {xp});
  expect_ok("clamp", [](const V& v) { return clamp(v[0], -0.5f, 0.5f); },
            {randn_leaf_away_from_zero({4, 5}, 5, 0.6f)});
}

TEST_CASE("gradcheck: binary ops with broadcasting") {
  const Tensor a = randn_leaf({3, 4, 5}, 10);
  const Tensor b = randn_leaf({4, 1}, 11);  // broadcasts over dims 0 and 2
  const Tensor c = randn_leaf({1, 1, 5}, 12);
  const Tensor bp = positive_leaf({4, 1}, 13);
  const Tensor ap = positive_leaf({3, 4, 5}, 14);
  expect_ok("add", [](const V& v) { return v[0] + v[1]; }, {a, b});
  expect_ok("sub", [](const V& v) { return v[0] - v[1]; }, {a, c});
  expect_ok("mul", [](const V& v) { return v[0] * v[1]; }, {a, b});
  expect_ok("mul_same", [](const V& v) { return v[0] * v[0]; }, {a});
  expect_ok("div", [](const V& v) { return v[0] / v[1]; }, {a, bp});
  expect_ok("pow", [](const V& v) { return pow(v[0], v[1]); }, {ap, b});
  // maximum/minimum away from ties: b + 3 never ties with a from a different distribution.
  const Tensor d = randn_leaf_away_from_zero({3, 4, 5}, 15, 0.05f);
  const Tensor z = Tensor::zeros({1});
  Tensor zl = z.clone();
  zl.requires_grad_(true);
  expect_ok("maximum", [](const V& v) { return maximum(v[0], v[1]); }, {d, zl});
  expect_ok("minimum", [](const V& v) { return minimum(v[0], v[1]); }, {d, zl});
}

TEST_CASE("gradcheck: where and masked_fill") {
  Generator g(20);
  const Tensor cond = gt(rand({3, 4}, g), 0.5f);
  const Tensor a = randn_leaf({3, 4}, 21), b = randn_leaf({4}, 22);
  expect_ok("where", [cond](const V& v) { return where(cond, v[0], v[1]); }, {a, b});
  const Tensor mask = gt(rand({3, 1}, g), 0.4f);
  expect_ok("masked_fill", [mask](const V& v) { return masked_fill(v[0], mask, -7.0f); }, {a});
}

TEST_CASE("gradcheck: reductions") {
  const Tensor x = randn_leaf({3, 4, 5}, 30);
  expect_ok("sum_all", [](const V& v) { return sum(v[0]); }, {x});
  expect_ok("sum_last", [](const V& v) { return sum(v[0], {-1}); }, {x});
  expect_ok("sum_first_keep", [](const V& v) { return sum(v[0], {0}, true); }, {x});
  expect_ok("sum_middle", [](const V& v) { return sum(v[0], {1}); }, {x});
  expect_ok("sum_0_2", [](const V& v) { return sum(v[0], {0, 2}); }, {x});
  expect_ok("mean_1_2", [](const V& v) { return mean(v[0], {1, 2}, true); }, {x});
  expect_ok("mean_all", [](const V& v) { return mean(v[0]); }, {x});
  expect_ok("max_last", [](const V& v) { return max(v[0], {-1}); }, {x});
  expect_ok("max_0_2", [](const V& v) { return max(v[0], {0, 2}, true); }, {x});
  expect_ok("max_all", [](const V& v) { return max(v[0]); }, {x});
  expect_ok("sum_to", [](const V& v) { return sum_to(v[0], {4, 1}); }, {x});
}

TEST_CASE("gradcheck: matmul, batched, broadcast and transposed views") {
  const Tensor a = randn_leaf({5, 7}, 40), b = randn_leaf({7, 3}, 41);
  expect_ok("matmul_2d", [](const V& v) { return matmul(v[0], v[1]); }, {a, b});
  const Tensor bt = randn_leaf({3, 7}, 42), at = randn_leaf({7, 5}, 43);
  expect_ok("matmul_a_bT", [](const V& v) { return matmul(v[0], v[1].t()); }, {a, bt});
  expect_ok("matmul_aT_b", [](const V& v) { return matmul(v[0].t(), v[1]); }, {at, b});
  expect_ok("matmul_aT_bT", [](const V& v) { return matmul(v[0].t(), v[1].t()); }, {at, bt});
  const Tensor a3 = randn_leaf({2, 5, 7}, 44), b3 = randn_leaf({2, 7, 3}, 45);
  expect_ok("bmm", [](const V& v) { return matmul(v[0], v[1]); }, {a3, b3});
  expect_ok("matmul_batch_x_2d", [](const V& v) { return matmul(v[0], v[1]); }, {a3, b});
  expect_ok("matmul_2d_x_batch", [](const V& v) { return matmul(v[0], v[1]); }, {a, b3});
  const Tensor a4 = randn_leaf({2, 1, 5, 7}, 46), b4 = randn_leaf({3, 7, 3}, 47);
  expect_ok("matmul_broadcast_batch", [](const V& v) { return matmul(v[0], v[1]); }, {a4, b4});
  const Tensor vec = randn_leaf({7}, 48);
  expect_ok("matvec", [](const V& v) { return matmul(v[0], v[1]); }, {a, vec});
  expect_ok("vecmat", [](const V& v) { return matmul(v[0], v[1]); }, {vec, b});
  // A permuted batch view: (5, 2, 7) -> (2, 5, 7) without copying.
  const Tensor ap = randn_leaf({5, 2, 7}, 49);
  expect_ok("matmul_permuted", [](const V& v) { return matmul(v[0].permute({1, 0, 2}), v[1]); }, {ap, b3});
}

TEST_CASE("gradcheck: linear") {
  const Tensor x = randn_leaf({2, 3, 6}, 50), w = randn_leaf({4, 6}, 51), b = randn_leaf({4}, 52);
  expect_ok("linear", [](const V& v) { return linear(v[0], v[1], v[2]); }, {x, w, b});
  expect_ok("linear_nobias", [](const V& v) { return linear(v[0], v[1]); }, {x, w});
  const Tensor xt = randn_leaf({6, 5}, 53);
  expect_ok("linear_transposed_input", [](const V& v) { return linear(v[0].t(), v[1], v[2]); }, {xt, w, b});
}

TEST_CASE("gradcheck: softmax, log_softmax, layer_norm") {
  const Tensor x = randn_leaf({3, 4, 6}, 60, 2.0f);
  expect_ok("softmax", [](const V& v) { return softmax(v[0], -1); }, {x});
  expect_ok("softmax_dim1", [](const V& v) { return softmax(v[0], 1); }, {x});
  expect_ok("log_softmax", [](const V& v) { return log_softmax(v[0], -1); }, {x});
  expect_ok("log_softmax_dim0", [](const V& v) { return log_softmax(v[0], 0); }, {x});
  const Tensor w = randn_leaf({6}, 61), b = randn_leaf({6}, 62);
  expect_ok("layer_norm", [](const V& v) { return layer_norm(v[0], v[1], v[2]); }, {x, w, b});
  expect_ok("layer_norm_noaffine", [](const V& v) { return layer_norm(v[0], Tensor(), Tensor()); }, {x});
  const Tensor xbig = randn_leaf({130, 6}, 63);  // more rows than one partial-sum block
  expect_ok("layer_norm_many_rows", [](const V& v) { return layer_norm(v[0], v[1], v[2]); }, {xbig, w, b});
  const Tensor xt = randn_leaf({6, 5}, 64);
  expect_ok("layer_norm_view", [](const V& v) { return layer_norm(v[0].t(), v[1], v[2]); }, {xt, w, b});
}

TEST_CASE("gradcheck: dropout and masked_mse") {
  const Tensor x = randn_leaf({4, 8}, 70);
  expect_ok("dropout",
            [](const V& v) {
              Generator g(99);
              return dropout(v[0], 0.3f, true, g);
            },
            {x});
  const Tensor t = randn_leaf({4, 8}, 71);
  Generator g(72);
  const Tensor mask = gt(rand({4, 1}, g), 0.3f);
  expect_ok("masked_mse", [mask](const V& v) { return masked_mse(v[0], v[1], mask); }, {x, t});
  expect_ok("mse", [](const V& v) { return masked_mse(v[0], v[1]); }, {x, t});
}

TEST_CASE("gradcheck: concat, stack, split, chunk, index_select, gather") {
  const Tensor a = randn_leaf({2, 3}, 80), b = randn_leaf({2, 5}, 81), c = randn_leaf({2, 3}, 82);
  expect_ok("concat", [](const V& v) { return concat({v[0], v[1], v[2]}, 1); }, {a, b, c});
  expect_ok("stack", [](const V& v) { return stack({v[0], v[1]}, 1); }, {a, c});
  expect_ok("split",
            [](const V& v) {
              auto parts = split(v[0], {1, 3, 1}, 1);
              return parts[0] * 2.0f + parts[2] - sum(parts[1], {1}, true);
            },
            {b});
  expect_ok("chunk",
            [](const V& v) {
              auto parts = chunk(v[0], 2, 0);
              return parts[0] * parts[1];
            },
            {b});
  const std::vector<int64_t> idx{2, 0, 2, -1};
  const Tensor x = randn_leaf({3, 4, 2}, 83);
  expect_ok("index_select", [idx](const V& v) { return index_select(v[0], 1, idx); }, {x});
  const std::vector<int64_t> gi{0, 3, 1, 1, 2, 0};
  expect_ok("gather", [gi](const V& v) { return gather(v[0], 1, {3, 2, 1}, gi); }, {x});
}

TEST_CASE("gradcheck: views (reshape, permute, slice, select, expand, squeeze, clone)") {
  const Tensor x = randn_leaf({2, 3, 4}, 90);
  expect_ok("reshape", [](const V& v) { return exp(v[0].reshape({6, 4})); }, {x});
  expect_ok("permute", [](const V& v) { return exp(v[0].permute({2, 0, 1})); }, {x});
  expect_ok("transpose_then_reshape",
            [](const V& v) {
              return v[0].transpose(0, 2).reshape({4, 6}) * 2.0f;
            },
            {x});
  expect_ok("slice_step", [](const V& v) { return tanh(v[0].slice(2, 1, 4, 2)); }, {x});
  expect_ok("select", [](const V& v) { return tanh(v[0].select(1, -1)); }, {x});
  const Tensor y = randn_leaf({3, 1}, 91);
  expect_ok("expand", [](const V& v) { return tanh(v[0].expand({2, 3, 5})); }, {y});
  expect_ok("squeeze_unsqueeze", [](const V& v) { return v[0].squeeze(1).unsqueeze(0) * 3.0f; }, {y});
  expect_ok("clone_contiguous", [](const V& v) { return v[0].permute({1, 0, 2}).contiguous().clone(); }, {x});
  // An op applied to a broadcast view and to a slice of a transposed view.
  expect_ok("view_chain",
            [](const V& v) {
              return softmax(v[0].t().slice(0, 1, 4), 0) * v[1].expand({3, 2});
            },
            {randn_leaf({2, 4}, 92), randn_leaf({1, 2}, 93)});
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
  expect_ok("layer_norm_from_output", [](const V& v) { return layer_norm(v[0], v[1], v[2]); }, {x, w, b});
  const Tensor xbig = randn_leaf({130, 6}, 92);
  expect_ok("layer_norm_from_output_many_rows", [](const V& v) { return layer_norm(v[0], v[1], v[2]); },
            {xbig, w, b});
  expect_ok("layer_norm_from_output_weight_only", [](const V& v) { return layer_norm(v[0], v[1], Tensor()); },
            {x, w});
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
  expect_ok("gelu_linear", [](const V& v) { return gelu_linear(v[0], v[1], v[2]); }, {h, w, b});
  expect_ok("gelu_linear_nobias", [](const V& v) { return gelu_linear(v[0], v[1]); }, {h, w});
  const Tensor ht = randn_leaf({6, 7}, 103);
  expect_ok("gelu_linear_transposed_input", [](const V& v) { return gelu_linear(v[0].t(), v[1], v[2]); },
            {ht, w, b});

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
