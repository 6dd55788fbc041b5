// Elementwise ops: the unary ones are pointwise<Op> of tensor/pointwise.h; the binary ones
// broadcast, with forward and backward side by side, and reduce their gradients back to each
// input's shape with sum_to.
#include <cmath>

#include "tensor/autograd.h"
#include "tensor/iter.h"
#include "tensor/ops.h"
#include "tensor/pointwise.h"

namespace m23 {

using iter::map_binary;
using iter::map_ternary;
using iter::map_unary;

namespace {

void check_defined(const Tensor& t, const char* op) { M23_CHECK(t.defined(), "{}: undefined tensor", op); }

// ---------------------------------------------------------------------------------------------
// Binary ops with broadcasting.

struct AddNode final : Node {
  float sign_b = 1.0f;  // add: +1, sub: -1
  const char* name() const override { return sign_b > 0 ? "add" : "sub"; }
  void backward(const Tensor& g) override {
    if (needs_grad(0)) accumulate(0, sum_to(g, inputs[0].shape));
    if (needs_grad(1)) accumulate(1, sum_to(sign_b > 0 ? g : neg(g), inputs[1].shape));
  }
};

struct MulNode final : Node {
  Saved a, b;  // each saved only if the other input needs grad
  const char* name() const override { return "mul"; }
  void backward(const Tensor& g) override {
    if (needs_grad(0)) accumulate(0, sum_to(mul(g, b.get("mul")), inputs[0].shape));
    if (needs_grad(1)) accumulate(1, sum_to(mul(g, a.get("mul")), inputs[1].shape));
  }
  void release() override {
    a.reset();
    b.reset();
  }
};

struct DivNode final : Node {
  Saved b, y;  // y = a / b: d/da = 1/b, d/db = -y/b
  const char* name() const override { return "div"; }
  void backward(const Tensor& g) override {
    const Tensor& bb = b.get("div");
    if (needs_grad(0)) accumulate(0, sum_to(div(g, bb), inputs[0].shape));
    if (needs_grad(1)) {
      const Tensor gy =
          map_binary(g, y.get("div"), g.shape(), "div", [](float gv, float yv) { return -gv * yv; });
      accumulate(1, sum_to(div(gy, bb), inputs[1].shape));
    }
  }
  void release() override {
    b.reset();
    y.reset();
  }
};

struct PowNode final : Node {
  Saved a, b, y;
  const char* name() const override { return "pow"; }
  void backward(const Tensor& g) override {
    const Tensor &aa = a.get("pow"), &bb = b.get("pow");
    const Shape& s = g.shape();
    if (needs_grad(0)) {  // b a^(b-1)
      const Tensor d = map_binary(aa, bb, s, "pow", [](float av, float bv) {
        return bv == 0.0f ? 0.0f : bv * std::pow(av, bv - 1.0f);
      });
      accumulate(0, sum_to(mul(g, d), inputs[0].shape));
    }
    if (needs_grad(1)) {  // a^b ln a, taken as 0 where a == 0 and b >= 0 (as PyTorch)
      const Tensor d = map_ternary(aa, bb, y.get("pow"), s, "pow", [](float av, float bv, float yv) {
        return (av == 0.0f && bv >= 0.0f) ? 0.0f : yv * std::log(av);
      });
      accumulate(1, sum_to(mul(g, d), inputs[1].shape));
    }
  }
  void release() override {
    a.reset();
    b.reset();
    y.reset();
  }
};

// maximum/minimum: the gradient goes to the selected input; ties split it in half (PyTorch).
struct MinMaxNode final : Node {
  Saved a, b;
  bool is_max = true;
  const char* name() const override { return is_max ? "maximum" : "minimum"; }
  void backward(const Tensor& g) override {
    const Tensor &aa = a.get(name()), &bb = b.get(name());
    const bool mx = is_max;
    auto share = [mx](float gv, float av, float bv) {
      if (av == bv) return 0.5f * gv;
      return ((av > bv) == mx) ? gv : 0.0f;
    };
    if (needs_grad(0))
      accumulate(0, sum_to(map_ternary(g, aa, bb, g.shape(), name(), share), inputs[0].shape));
    if (needs_grad(1))
      accumulate(1, sum_to(map_ternary(g, bb, aa, g.shape(), name(), share), inputs[1].shape));
  }
  void release() override {
    a.reset();
    b.reset();
  }
};

struct WhereNode final : Node {
  Saved cond;
  const char* name() const override { return "where"; }
  void backward(const Tensor& g) override {
    const Tensor& c = cond.get("where");
    if (needs_grad(1))
      accumulate(1, sum_to(map_binary(c, g, g.shape(), "where",
                                      [](float cv, float gv) { return cv != 0.0f ? gv : 0.0f; }),
                           inputs[1].shape));
    if (needs_grad(2))
      accumulate(2, sum_to(map_binary(c, g, g.shape(), "where",
                                      [](float cv, float gv) { return cv != 0.0f ? 0.0f : gv; }),
                           inputs[2].shape));
  }
  void release() override { cond.reset(); }
};

}  // namespace

// ---- unary (the ops of tensor/pointwise.h) ----

Tensor neg(const Tensor& x) { return pointwise<Neg>(x); }
Tensor exp(const Tensor& x) { return pointwise<Exp>(x); }
Tensor log(const Tensor& x) { return pointwise<Log>(x); }
Tensor sqrt(const Tensor& x) { return pointwise<Sqrt>(x); }
Tensor rsqrt(const Tensor& x) { return pointwise<Rsqrt>(x); }
Tensor abs(const Tensor& x) { return pointwise<Abs>(x); }
Tensor square(const Tensor& x) { return pointwise<Square>(x); }
Tensor sin(const Tensor& x) { return pointwise<Sin>(x); }
Tensor cos(const Tensor& x) { return pointwise<Cos>(x); }
Tensor tanh(const Tensor& x) { return pointwise<Tanh>(x); }
Tensor sigmoid(const Tensor& x) { return pointwise<Sigmoid>(x); }
Tensor relu(const Tensor& x) { return pointwise<Relu>(x); }
Tensor leaky_relu(const Tensor& x, float negative_slope) { return pointwise<LeakyRelu>(x, {negative_slope}); }
Tensor gelu(const Tensor& x) { return pointwise<Gelu>(x); }
Tensor silu(const Tensor& x) { return pointwise<Silu>(x); }
Tensor pow(const Tensor& a, float p) { return pointwise<PowScalar>(a, {p}); }
Tensor mul(const Tensor& a, float s) { return pointwise<MulScalar>(a, {s}); }
Tensor add(const Tensor& a, float s) { return pointwise<AddScalar>(a, {s}); }
Tensor rsub(float s, const Tensor& a) { return add(neg(a), s); }
Tensor rdiv(float s, const Tensor& a) { return pointwise<Rdiv>(a, {s}); }

Tensor clamp(const Tensor& a, float lo, float hi) {
  M23_CHECK(lo <= hi, "clamp: lo {} > hi {}", lo, hi);
  return pointwise<Clamp>(a, {lo, hi});
}

// ---- binary ----

namespace {
Shape bshape(const Tensor& a, const Tensor& b, const char* op) {
  check_defined(a, op);
  check_defined(b, op);
  return broadcast_shapes(a.shape(), b.shape(), op);
}
}  // namespace

Tensor add(const Tensor& a, const Tensor& b) {
  const Shape s = bshape(a, b, "add");
  auto node = make_node<AddNode>({&a, &b});
  Tensor y = map_binary(a, b, s, "add", [](float x, float z) { return x + z; });
  attach(y, node);
  return y;
}

Tensor sub(const Tensor& a, const Tensor& b) {
  const Shape s = bshape(a, b, "sub");
  auto node = make_node<AddNode>({&a, &b});
  Tensor y = map_binary(a, b, s, "sub", [](float x, float z) { return x - z; });
  if (node) {
    node->sign_b = -1.0f;
    attach(y, node);
  }
  return y;
}

Tensor mul(const Tensor& a, const Tensor& b) {
  const Shape s = bshape(a, b, "mul");
  auto node = make_node<MulNode>({&a, &b});
  Tensor y = map_binary(a, b, s, "mul", [](float x, float z) { return x * z; });
  if (node) {
    if (node->needs_grad(1)) node->a = a;
    if (node->needs_grad(0)) node->b = b;
    attach(y, node);
  }
  return y;
}

Tensor div(const Tensor& a, const Tensor& b) {
  const Shape s = bshape(a, b, "div");
  auto node = make_node<DivNode>({&a, &b});
  Tensor y = map_binary(a, b, s, "div", [](float x, float z) { return x / z; });
  if (node) {
    node->b = b;
    if (node->needs_grad(1)) node->y = y;
    attach(y, node);
  }
  return y;
}

Tensor pow(const Tensor& a, const Tensor& b) {
  const Shape s = bshape(a, b, "pow");
  auto node = make_node<PowNode>({&a, &b});
  Tensor y = map_binary(a, b, s, "pow", [](float x, float z) { return std::pow(x, z); });
  if (node) {
    node->a = a;
    node->b = b;
    if (node->needs_grad(1)) node->y = y;
    attach(y, node);
  }
  return y;
}

namespace {
Tensor min_max(const Tensor& a, const Tensor& b, bool is_max) {
  const char* op = is_max ? "maximum" : "minimum";
  const Shape s = bshape(a, b, op);
  auto node = make_node<MinMaxNode>({&a, &b});
  Tensor y = is_max ? map_binary(a, b, s, op, [](float x, float z) { return x > z ? x : z; })
                    : map_binary(a, b, s, op, [](float x, float z) { return x < z ? x : z; });
  if (node) {
    node->a = a;
    node->b = b;
    node->is_max = is_max;
    attach(y, node);
  }
  return y;
}
}  // namespace

Tensor maximum(const Tensor& a, const Tensor& b) { return min_max(a, b, true); }
Tensor minimum(const Tensor& a, const Tensor& b) { return min_max(a, b, false); }

// ---- comparisons (no gradient) ----

Tensor eq(const Tensor& a, const Tensor& b) {
  return map_binary(a, b, bshape(a, b, "eq"), "eq", [](float x, float z) { return x == z ? 1.0f : 0.0f; });
}
Tensor lt(const Tensor& a, const Tensor& b) {
  return map_binary(a, b, bshape(a, b, "lt"), "lt", [](float x, float z) { return x < z ? 1.0f : 0.0f; });
}
Tensor gt(const Tensor& a, const Tensor& b) {
  return map_binary(a, b, bshape(a, b, "gt"), "gt", [](float x, float z) { return x > z ? 1.0f : 0.0f; });
}
Tensor lt(const Tensor& a, float s) {
  check_defined(a, "lt");
  return map_unary(a, [s](float x) { return x < s ? 1.0f : 0.0f; });
}
Tensor gt(const Tensor& a, float s) {
  check_defined(a, "gt");
  return map_unary(a, [s](float x) { return x > s ? 1.0f : 0.0f; });
}

// ---- selection ----

Tensor where(const Tensor& cond, const Tensor& a, const Tensor& b) {
  check_defined(cond, "where");
  const Shape s = broadcast_shapes(cond.shape(), bshape(a, b, "where"), "where");
  auto node = make_node<WhereNode>({&cond, &a, &b});
  Tensor y = map_ternary(cond, a, b, s, "where", [](float c, float x, float z) { return c != 0.0f ? x : z; });
  if (node) {
    node->inputs[0] = Edge{};  // the condition gets no gradient
    node->cond = cond;
    attach(y, node);
  }
  return y;
}

Tensor masked_fill(const Tensor& x, const Tensor& mask, float value) {
  check_defined(x, "masked_fill");
  check_defined(mask, "masked_fill");
  const Shape s = broadcast_shapes(x.shape(), mask.shape(), "masked_fill");
  M23_CHECK(s == x.shape(), "masked_fill: mask of shape {} does not broadcast to the input's shape {}",
            mask.shape(), x.shape());
  return where(mask, Tensor::scalar(value), x);
}

}  // namespace m23
