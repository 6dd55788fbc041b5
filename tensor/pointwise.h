#pragma once
// Unary pointwise ops, each declared once as a struct:
//
//   struct Silu {
//     static constexpr const char* name = "silu";       // the node's name in errors
//     static constexpr Saves saves = Saves::kInput;     // what backward keeps: x, y or nothing
//     static float f(float x) { ... }                   // forward, y = f(x)
//     static float df(float x) { ... }                  // dy/dx from the saved value (x or y)
//   };
//
// and applied with pointwise<Silu>(x), or pointwise<LeakyRelu>(x, {slope}) for ops with
// parameters (non-static members). Backward is g * df(saved); with Saves::kNothing, df() takes no
// argument and g passes through unchanged when df() == 1. An op whose gradient is a selection
// rather than a product defines grad(g, saved) instead of df (Clamp: g is dropped, not multiplied
// by 0, outside [lo, hi], so an infinite g gives 0 there, not NaN).
//
// pointwise<Op>(x) accepts any strides and returns a fresh contiguous tensor; f runs in
// iter::map_unary (vectorised, rows split across threads, each element computed by one thread).
// The public functions of tensor/ops.h (exp, silu, ...) are thin wrappers over these.
#include <cmath>

#include "tensor/autograd.h"
#include "tensor/iter.h"
#include "tensor/kernels/vmath.h"

namespace m23 {

enum class Saves { kNothing, kInput, kOutput };

// ---- ops whose derivative needs nothing ----

struct Neg {
  static constexpr const char* name = "neg";
  static constexpr Saves saves = Saves::kNothing;
  static float f(float x) { return -x; }
  static float df() { return -1.0f; }
};
struct AddScalar {  // x + s
  static constexpr const char* name = "add_scalar";
  static constexpr Saves saves = Saves::kNothing;
  float s = 0.0f;
  float f(float x) const { return x + s; }
  static float df() { return 1.0f; }
};
struct MulScalar {  // x * s
  static constexpr const char* name = "mul_scalar";
  static constexpr Saves saves = Saves::kNothing;
  float s = 1.0f;
  float f(float x) const { return x * s; }
  float df() const { return s; }
};

// ---- ops whose derivative is a function of the output y ----

struct Exp {
  static constexpr const char* name = "exp";
  static constexpr Saves saves = Saves::kOutput;
  static float f(float x) { return vmath::vexp(x); }
  static float df(float y) { return y; }
};
struct Sqrt {
  static constexpr const char* name = "sqrt";
  static constexpr Saves saves = Saves::kOutput;
  static float f(float x) { return std::sqrt(x); }
  static float df(float y) { return 0.5f / y; }
};
struct Rsqrt {
  static constexpr const char* name = "rsqrt";
  static constexpr Saves saves = Saves::kOutput;
  static float f(float x) { return 1.0f / std::sqrt(x); }
  static float df(float y) { return -0.5f * y * y * y; }
};
struct Tanh {
  static constexpr const char* name = "tanh";
  static constexpr Saves saves = Saves::kOutput;
  static float f(float x) { return vmath::vtanh(x); }
  static float df(float y) { return 1.0f - y * y; }
};
struct Sigmoid {
  static constexpr const char* name = "sigmoid";
  static constexpr Saves saves = Saves::kOutput;
  static float f(float x) { return vmath::vsigmoid(x); }
  static float df(float y) { return y * (1.0f - y); }
};

// ---- ops whose derivative is a function of the input x ----

struct Log {
  static constexpr const char* name = "log";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return std::log(x); }
  static float df(float x) { return 1.0f / x; }
};
struct Abs {  // gradient 0 at 0
  static constexpr const char* name = "abs";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return std::fabs(x); }
  static float df(float x) { return x > 0 ? 1.0f : (x < 0 ? -1.0f : 0.0f); }
};
struct Square {
  static constexpr const char* name = "square";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return x * x; }
  static float df(float x) { return 2.0f * x; }
};
struct Sin {
  static constexpr const char* name = "sin";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return std::sin(x); }
  static float df(float x) { return std::cos(x); }
};
struct Cos {
  static constexpr const char* name = "cos";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return std::cos(x); }
  static float df(float x) { return -std::sin(x); }
};
struct Relu {  // gradient 0 at 0
  static constexpr const char* name = "relu";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return x > 0 ? x : 0.0f; }
  static float df(float x) { return x > 0 ? 1.0f : 0.0f; }
};
struct LeakyRelu {  // gradient `slope` at 0
  static constexpr const char* name = "leaky_relu";
  static constexpr Saves saves = Saves::kInput;
  float slope = 0.01f;
  float f(float x) const { return x > 0 ? x : x * slope; }
  float df(float x) const { return x > 0 ? 1.0f : slope; }
};
struct Gelu {  // exact erf form: x Phi(x); derivative Phi(x) + x phi(x)
  static constexpr const char* name = "gelu";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return vmath::vgelu(x); }
  static float df(float x) { return vmath::vgelu_grad(x); }
};
struct Silu {  // x sigmoid(x)
  static constexpr const char* name = "silu";
  static constexpr Saves saves = Saves::kInput;
  static float f(float x) { return x * vmath::vsigmoid(x); }
  static float df(float x) {
    const float s = vmath::vsigmoid(x);
    return s * (1.0f + x * (1.0f - s));
  }
};
struct PowScalar {  // x^p; derivative p x^(p-1), 0 for p == 0
  static constexpr const char* name = "pow_scalar";
  static constexpr Saves saves = Saves::kInput;
  float p = 1.0f;
  float f(float x) const { return std::pow(x, p); }
  float df(float x) const { return p == 0.0f ? 0.0f : p * std::pow(x, p - 1.0f); }
};
struct Rdiv {  // s / x
  static constexpr const char* name = "rdiv";
  static constexpr Saves saves = Saves::kInput;
  float s = 1.0f;
  float f(float x) const { return s / x; }
  float df(float x) const { return -s / (x * x); }
};
struct Clamp {  // gradient g inside [lo, hi] (both ends included), 0 outside
  static constexpr const char* name = "clamp";
  static constexpr Saves saves = Saves::kInput;
  float lo = 0.0f, hi = 0.0f;
  float f(float x) const { return x < lo ? lo : (x > hi ? hi : x); }
  float grad(float g, float x) const { return (x >= lo && x <= hi) ? g : 0.0f; }
};

// ---------------------------------------------------------------------------------------------

template <class Op>
struct PointwiseNode final : Node {
  Op op;
  Saved saved;  // x or y, as Op::saves says
  const char* name() const override { return Op::name; }
  void backward(const Tensor& g) override {
    const Op o = op;
    if constexpr (Op::saves == Saves::kNothing) {
      const float d = o.df();
      accumulate(0, d == 1.0f ? g : iter::map_unary(g, [d](float gv) { return gv * d; }));
    } else if constexpr (requires { o.grad(0.0f, 0.0f); }) {
      accumulate(0, iter::map_binary(g, saved.get(Op::name), g.shape(), Op::name,
                                     [o](float gv, float sv) { return o.grad(gv, sv); }));
    } else {
      accumulate(0, iter::map_binary(g, saved.get(Op::name), g.shape(), Op::name,
                                     [o](float gv, float sv) { return gv * o.df(sv); }));
    }
  }
  void release() override { saved.reset(); }
};

template <class Op>
Tensor pointwise(const Tensor& x, const Op& op = {}) {
  M23_CHECK(x.defined(), "{}: undefined tensor", Op::name);
  auto node = make_node<PointwiseNode<Op>>({&x});
  Tensor y = iter::map_unary(x, [op](float v) { return op.f(v); });
  if (node) {
    node->op = op;
    if constexpr (Op::saves == Saves::kInput) node->saved = x;
    if constexpr (Op::saves == Saves::kOutput) node->saved = y;
    attach(y, node);
  }
  return y;
}

}  // namespace m23
