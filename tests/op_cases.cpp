#include "tests/op_cases.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <utility>

#include "tensor/ops.h"
#include "tensor/rng.h"

namespace m23::testing {
namespace {

using V = std::vector<Tensor>;

// The decoder's sizes for the benchmarks: 32 sequences x 197 frames of 512 or 1024 features; its
// attention scores, 32 sequences x 4 heads x 197 x 197.
constexpr int64_t kRows = 8 * 4 * 197;

Input normal(Shape s, float scale = 1.0f) { return {std::move(s), Init::kNormal, scale}; }
Input positive(Shape s) { return {std::move(s), Init::kPositive}; }
Input distinct(Shape s) { return {std::move(s), Init::kDistinct}; }
Input zeros(Shape s) { return {std::move(s), Init::kZeros}; }
Input mask(Shape s) { return {std::move(s), Init::kMask, 1.0f, /*grad=*/false}; }

// Between the elements of a strided view: far from every input's values (an op that read it would
// be far off), finite so that the finite differences there stay defined (and 0).
constexpr float kPad = 1000.0f;

const std::vector<int64_t> kIndex{2, 0, 2, -1};        // index_select along a dim of 4
const std::vector<int64_t> kGather{0, 3, 1, 1, 2, 0};  // gather (3, 2, 1) from (3, 4, 2) along 1

std::vector<OpCase> build_cases() {
  std::vector<OpCase> c;
  // ---- unary (tensor/pointwise.h) ----
  const Shape u{4, 5};
  c.push_back({"neg", {normal(u)}, [](const V& v) { return neg(v[0]); }});
  c.push_back({"exp", {normal(u)}, [](const V& v) { return exp(v[0]); }});
  c.push_back({"log", {positive(u)}, [](const V& v) { return log(v[0]); }});
  c.push_back({"sqrt", {positive(u)}, [](const V& v) { return sqrt(v[0]); }});
  c.push_back({"rsqrt", {positive(u)}, [](const V& v) { return rsqrt(v[0]); }});
  c.push_back(
      {.name = "abs", .inputs = {normal(u)}, .fn = [](const V& v) { return abs(v[0]); }, .kinks = {0.0f}});
  c.push_back({"square", {normal(u)}, [](const V& v) { return square(v[0]); }});
  c.push_back({"sin", {normal(u)}, [](const V& v) { return sin(v[0]); }});
  c.push_back({"cos", {normal(u)}, [](const V& v) { return cos(v[0]); }});
  c.push_back({"tanh", {normal(u)}, [](const V& v) { return tanh(v[0]); }});
  c.push_back({"sigmoid", {normal(u)}, [](const V& v) { return sigmoid(v[0]); }});
  c.push_back(
      {.name = "relu", .inputs = {normal(u)}, .fn = [](const V& v) { return relu(v[0]); }, .kinks = {0.0f}});
  c.push_back({.name = "leaky_relu",
               .inputs = {normal({3, 5})},
               .fn = [](const V& v) { return leaky_relu(v[0], 0.2f); },
               .kinks = {0.0f}});
  c.push_back({.name = "gelu",
               .inputs = {normal(u)},
               .fn = [](const V& v) { return gelu(v[0]); },
               .bench_shapes = {{kRows, 1024}}});
  c.push_back({"silu", {normal(u)}, [](const V& v) { return silu(v[0]); }});
  c.push_back({"pow_scalar", {positive(u)}, [](const V& v) { return pow(v[0], 2.5f); }});
  c.push_back({"pow_scalar_int", {normal(u)}, [](const V& v) { return pow(v[0], 3.0f); }});
  c.push_back({"mul_scalar", {normal(u)}, [](const V& v) { return v[0] * 3.0f; }});
  c.push_back({"add_scalar", {normal(u)}, [](const V& v) { return v[0] + 3.0f; }});
  c.push_back({"rsub", {normal(u)}, [](const V& v) { return 1.0f - v[0]; }});
  c.push_back({"rdiv", {positive(u)}, [](const V& v) { return 2.0f / v[0]; }});
  c.push_back({.name = "clamp",
               .inputs = {normal(u)},
               .fn = [](const V& v) { return clamp(v[0], -0.5f, 0.5f); },
               .kinks = {-0.5f, 0.5f}});

  // ---- binary, broadcasting ----
  const Shape a{3, 4, 5};
  c.push_back({.name = "add",
               .inputs = {normal(a), normal({4, 1})},
               .fn = [](const V& v) { return v[0] + v[1]; },
               .bench_shapes = {{kRows, 512}, {512}}});
  c.push_back({"sub", {normal(a), normal({1, 1, 5})}, [](const V& v) { return v[0] - v[1]; }});
  c.push_back({"mul", {normal(a), normal({4, 1})}, [](const V& v) { return v[0] * v[1]; }});
  c.push_back({"mul_same", {normal(a)}, [](const V& v) { return v[0] * v[0]; }});
  c.push_back({"div", {normal(a), positive({4, 1})}, [](const V& v) { return v[0] / v[1]; }});
  c.push_back({"pow", {positive(a), normal({4, 1})}, [](const V& v) { return pow(v[0], v[1]); }});
  // Against zeros: the kink (a tie) is at 0.
  c.push_back({.name = "maximum",
               .inputs = {normal(a), zeros({1})},
               .fn = [](const V& v) { return maximum(v[0], v[1]); },
               .kinks = {0.0f}});
  c.push_back({.name = "minimum",
               .inputs = {normal(a), zeros({1})},
               .fn = [](const V& v) { return minimum(v[0], v[1]); },
               .kinks = {0.0f}});
  c.push_back({"where", {mask({3, 4}), normal({3, 4}), normal({4})}, [](const V& v) {
                 return where(v[0], v[1], v[2]);
               }});
  c.push_back({"masked_fill", {normal({3, 4}), mask({3, 1})}, [](const V& v) {
                 return masked_fill(v[0], v[1], -7.0f);
               }});

  // ---- reductions ----
  c.push_back({"sum_all", {normal(a)}, [](const V& v) { return sum(v[0]); }});
  c.push_back({"sum_last", {normal(a)}, [](const V& v) { return sum(v[0], {-1}); }});
  c.push_back({"sum_first_keep", {normal(a)}, [](const V& v) { return sum(v[0], {0}, true); }});
  c.push_back({"sum_middle", {normal(a)}, [](const V& v) { return sum(v[0], {1}); }});
  c.push_back({"sum_0_2", {normal(a)}, [](const V& v) { return sum(v[0], {0, 2}); }});
  c.push_back({.name = "sum_rows",  // a bias gradient
               .inputs = {normal({6, 5})},
               .fn = [](const V& v) { return sum(v[0], {0}); },
               .bench_shapes = {{kRows, 512}}});
  c.push_back({"mean_1_2", {normal(a)}, [](const V& v) { return mean(v[0], {1, 2}, true); }});
  c.push_back({"mean_all", {normal(a)}, [](const V& v) { return mean(v[0]); }});
  c.push_back({"max_last", {distinct(a)}, [](const V& v) { return max(v[0], {-1}); }});
  c.push_back({"max_0_2", {distinct(a)}, [](const V& v) { return max(v[0], {0, 2}, true); }});
  c.push_back({"max_all", {distinct(a)}, [](const V& v) { return max(v[0]); }});
  c.push_back({"sum_to", {normal(a)}, [](const V& v) { return sum_to(v[0], {4, 1}); }});

  // ---- matmul, linear ----
  auto mm = [](const V& v) { return matmul(v[0], v[1]); };
  c.push_back({"matmul_2d", {normal({5, 7}), normal({7, 3})}, mm});
  c.push_back(
      {"matmul_a_bT", {normal({5, 7}), normal({3, 7})}, [](const V& v) { return matmul(v[0], v[1].t()); }});
  c.push_back(
      {"matmul_aT_b", {normal({7, 5}), normal({7, 3})}, [](const V& v) { return matmul(v[0].t(), v[1]); }});
  c.push_back({"matmul_aT_bT", {normal({7, 5}), normal({3, 7})}, [](const V& v) {
                 return matmul(v[0].t(), v[1].t());
               }});
  c.push_back({"bmm", {normal({2, 5, 7}), normal({2, 7, 3})}, mm});
  c.push_back({"matmul_batch_x_2d", {normal({2, 5, 7}), normal({7, 3})}, mm});
  c.push_back({"matmul_2d_x_batch", {normal({5, 7}), normal({2, 7, 3})}, mm});
  c.push_back({"matmul_broadcast_batch", {normal({2, 1, 5, 7}), normal({3, 7, 3})}, mm});
  c.push_back({"matvec", {normal({5, 7}), normal({7})}, mm});
  c.push_back({"vecmat", {normal({7}), normal({7, 3})}, mm});
  c.push_back({"matmul_permuted", {normal({5, 2, 7}), normal({2, 7, 3})}, [](const V& v) {
                 return matmul(v[0].permute({1, 0, 2}), v[1]);
               }});
  const Shape lx{2, 3, 6}, lw{4, 6}, lb{4};
  c.push_back(
      {"linear", {normal(lx), normal(lw), normal(lb)}, [](const V& v) { return linear(v[0], v[1], v[2]); }});
  c.push_back({"linear_nobias", {normal(lx), normal(lw)}, [](const V& v) { return linear(v[0], v[1]); }});
  c.push_back({"linear_transposed_input", {normal({6, 5}), normal(lw), normal(lb)}, [](const V& v) {
                 return linear(v[0].t(), v[1], v[2]);
               }});
  const Shape gh{2, 5, 6};
  c.push_back({"gelu_linear", {normal(gh), normal(lw), normal(lb)}, [](const V& v) {
                 return gelu_linear(v[0], v[1], v[2]);
               }});
  c.push_back(
      {"gelu_linear_nobias", {normal(gh), normal(lw)}, [](const V& v) { return gelu_linear(v[0], v[1]); }});
  c.push_back({"gelu_linear_transposed_input", {normal({6, 7}), normal(lw), normal(lb)}, [](const V& v) {
                 return gelu_linear(v[0].t(), v[1], v[2]);
               }});

  // ---- softmax, layer_norm, dropout, masked_mse ----
  const Shape sx{3, 4, 6};
  c.push_back({.name = "softmax",
               .inputs = {normal(sx, 2.0f)},
               .fn = [](const V& v) { return softmax(v[0], -1); },
               .bench_shapes = {{32 * 4, 197, 197}}});
  c.push_back({"softmax_dim1", {normal(sx, 2.0f)}, [](const V& v) { return softmax(v[0], 1); }});
  c.push_back({"log_softmax", {normal(sx, 2.0f)}, [](const V& v) { return log_softmax(v[0], -1); }});
  c.push_back({"log_softmax_dim0", {normal(sx, 2.0f)}, [](const V& v) { return log_softmax(v[0], 0); }});
  auto ln = [](const V& v) { return layer_norm(v[0], v[1], v[2]); };
  c.push_back({.name = "layer_norm",
               .inputs = {normal(sx, 2.0f), normal({6}), normal({6})},
               .fn = ln,
               .bench_shapes = {{kRows, 512}, {512}, {512}}});
  c.push_back({"layer_norm_noaffine", {normal(sx, 2.0f)}, [](const V& v) {
                 return layer_norm(v[0], Tensor(), Tensor());
               }});
  // More rows than one block of layer_norm's per-column partial sums.
  c.push_back({"layer_norm_many_rows", {normal({130, 6}), normal({6}), normal({6})}, ln});
  c.push_back({"layer_norm_view", {normal({6, 5}), normal({6}), normal({6})}, [](const V& v) {
                 return layer_norm(v[0].t(), v[1], v[2]);
               }});
  // Weights away from 0 and small biases: the backward from the output.
  c.push_back({"layer_norm_from_output", {normal(sx, 2.0f), positive({6}), normal({6}, 0.5f)}, ln});
  c.push_back({"layer_norm_from_output_many_rows", {normal({130, 6}), positive({6}), normal({6}, 0.5f)}, ln});
  c.push_back({"layer_norm_from_output_weight_only", {normal(sx, 2.0f), positive({6})}, [](const V& v) {
                 return layer_norm(v[0], v[1], Tensor());
               }});
  c.push_back({"dropout", {normal({4, 8})}, [](const V& v) {
                 Generator g(99);
                 return dropout(v[0], 0.3f, true, g);
               }});
  c.push_back({"masked_mse", {normal({4, 8}), normal({4, 8}), mask({4, 1})}, [](const V& v) {
                 return masked_mse(v[0], v[1], v[2]);
               }});
  c.push_back({"mse", {normal({4, 8}), normal({4, 8})}, [](const V& v) { return masked_mse(v[0], v[1]); }});

  // ---- joining, splitting, indexing ----
  c.push_back({"concat", {normal({2, 3}), normal({2, 5}), normal({2, 3})}, [](const V& v) {
                 return concat({v[0], v[1], v[2]}, 1);
               }});
  c.push_back({"stack", {normal({2, 3}), normal({2, 3})}, [](const V& v) { return stack({v[0], v[1]}, 1); }});
  c.push_back({"split", {normal({2, 5})}, [](const V& v) {
                 auto parts = split(v[0], {1, 3, 1}, 1);
                 return parts[0] * 2.0f + parts[2] - sum(parts[1], {1}, true);
               }});
  c.push_back({"chunk", {normal({2, 5})}, [](const V& v) {
                 auto parts = chunk(v[0], 2, 0);
                 return parts[0] * parts[1];
               }});
  c.push_back(
      {"index_select", {normal({3, 4, 2})}, [](const V& v) { return index_select(v[0], 1, kIndex); }});
  c.push_back({"gather", {normal({3, 4, 2})}, [](const V& v) {
                 return gather(v[0], 1, {3, 2, 1}, kGather);
               }});

  // ---- views and copies (tensor/tensor.h) ----
  const Shape w{2, 3, 4};
  c.push_back({.name = "view",
               .inputs = {normal(w)},
               .fn =
                   [](const V& v) {
                     return v[0].view({6, 4}) * 2.0f;
                   },
               .views = false});
  c.push_back({"reshape", {normal(w)}, [](const V& v) { return exp(v[0].reshape({6, 4})); }});
  c.push_back({"flatten", {normal(w)}, [](const V& v) { return v[0].flatten() * 2.0f; }});
  c.push_back({"permute", {normal(w)}, [](const V& v) { return exp(v[0].permute({2, 0, 1})); }});
  c.push_back({"transpose_then_reshape", {normal(w)}, [](const V& v) {
                 return v[0].transpose(0, 2).reshape({4, 6}) * 2.0f;
               }});
  c.push_back({.name = "permute_contiguous",  // (L, N, D) -> (N, L, D)
               .inputs = {normal(w)},
               .fn =
                   [](const V& v) {
                     return v[0].permute({1, 0, 2}).contiguous();
                   },
               .bench_shapes = {{197, 32, 512}}});
  c.push_back({"slice_step", {normal(w)}, [](const V& v) { return tanh(v[0].slice(2, 1, 4, 2)); }});
  c.push_back({"select", {normal(w)}, [](const V& v) { return tanh(v[0].select(1, -1)); }});
  c.push_back({"expand", {normal({3, 1})}, [](const V& v) { return tanh(v[0].expand({2, 3, 5})); }});
  c.push_back({"squeeze_unsqueeze", {normal({3, 1})}, [](const V& v) {
                 return v[0].squeeze(1).unsqueeze(0) * 3.0f;
               }});
  c.push_back({"clone_contiguous", {normal(w)}, [](const V& v) {
                 return v[0].permute({1, 0, 2}).contiguous().clone();
               }});
  // An op on a slice of a transposed view, times a broadcast view.
  c.push_back({"view_chain", {normal({2, 4}), normal({1, 2})}, [](const V& v) {
                 return softmax(v[0].t().slice(0, 1, 4), 0) * v[1].expand({3, 2});
               }});

  std::set<std::string> names;
  for (const OpCase& k : c) M23_CHECK(names.insert(k.name).second, "op_cases: case '{}' twice", k.name);
  return c;
}

// FNV-1a: a seed from the case's name, the same on every platform.
uint64_t name_seed(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char ch : s) h = (h ^ ch) * 1099511628211ull;
  return h;
}

Tensor draw(const Input& in, const Shape& shape, uint64_t seed, const OpCase& c) {
  Generator g(seed);
  Tensor t;
  switch (in.init) {
    case Init::kNormal: {
      t = randn(shape, g);
      float* p = t.data();
      for (int64_t i = 0; i < t.numel(); ++i) {
        p[i] *= in.scale;
        for (float k : c.kinks)
          if (std::fabs(p[i] - k) < c.margin) p[i] += p[i] < k ? -c.margin : c.margin;
      }
      return t;
    }
    case Init::kPositive:
      t = rand(shape, g);
      for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = (t.data()[i] + 0.5f) * in.scale;
      return t;
    case Init::kDistinct: {
      t = Tensor::empty(shape);
      float* p = t.data();
      const int64_t n = t.numel();
      for (int64_t i = 0; i < n; ++i) p[i] = static_cast<float>(i - n / 2) * 0.1f * in.scale;
      for (int64_t i = n - 1; i > 0; --i) {  // Fisher-Yates
        const auto j =
            static_cast<int64_t>(uniform_at(seed, static_cast<uint64_t>(i)) * static_cast<float>(i + 1));
        std::swap(p[i], p[std::min(j, i)]);
      }
      return t;
    }
    case Init::kZeros:
      return Tensor::zeros(shape);
    case Init::kMask:
      t = rand(shape, g);
      for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = t.data()[i] < 0.5f ? 0.0f : 1.0f;
      return t;
  }
  return t;
}

}  // namespace

const std::vector<OpCase>& op_cases() {
  static const std::vector<OpCase> cases = build_cases();
  return cases;
}

const char* layout_name(Layout l) {
  static constexpr const char* kNames[] = {"contiguous", "transposed", "strided"};
  return kNames[static_cast<int>(l)];
}

std::vector<Tensor> make_values(const OpCase& c, const std::vector<Shape>& shapes) {
  M23_CHECK(shapes.empty() || shapes.size() == c.inputs.size(), "op case {}: {} shapes for {} inputs", c.name,
            shapes.size(), c.inputs.size());
  const uint64_t seed = name_seed(c.name);
  std::vector<Tensor> out;
  for (size_t i = 0; i < c.inputs.size(); ++i)
    out.push_back(draw(c.inputs[i], shapes.empty() ? c.inputs[i].shape : shapes[i], seed + 7919 * i, c));
  return out;
}

LaidOut lay_out(const OpCase& c, Layout layout) {
  M23_CHECK(c.views || layout == Layout::kContiguous, "op case {}: contiguous inputs only", c.name);
  const std::vector<Tensor> values = make_values(c);
  LaidOut out;
  std::vector<std::function<Tensor(const Tensor&)>> views;
  auto transposed = [](const Tensor& t) { return t.transpose(-2, -1); };
  for (size_t i = 0; i < values.size(); ++i) {
    const Tensor& v = values[i];
    Layout l = layout;
    // A transpose is no view change with fewer than 2 dims or a size-1 dim: stride those instead.
    if (l == Layout::kTransposed && (v.ndim() < 2 || transposed(v).is_contiguous())) l = Layout::kStrided;
    if (l == Layout::kStrided && v.ndim() < 1) l = Layout::kContiguous;
    Tensor leaf;
    switch (l) {
      case Layout::kContiguous:
        leaf = v.clone();
        views.emplace_back([](const Tensor& t) { return t; });
        break;
      case Layout::kTransposed:
        leaf = transposed(v).clone();
        views.emplace_back(transposed);
        break;
      case Layout::kStrided: {
        const int64_t n = v.size(-1);
        Shape s = v.shape();
        s[s.ndim() - 1] = 2 * n + 1;
        leaf = Tensor::full(s, kPad);
        auto strided = [n](const Tensor& t) { return t.slice(-1, 1, 2 * n + 1, 2); };
        Tensor dst = strided(leaf);
        dst.copy_(v);
        views.emplace_back(strided);
        break;
      }
    }
    if (c.inputs[i].grad) leaf.requires_grad_(true);
    out.leaves.push_back(leaf);
  }
  out.view = [views](const std::vector<Tensor>& leaves) {
    std::vector<Tensor> xs;
    for (size_t i = 0; i < leaves.size(); ++i) xs.push_back(views[i](leaves[i]));
    return xs;
  };
  out.fn = [fn = c.fn, view = out.view](const std::vector<Tensor>& leaves) { return fn(view(leaves)); };
  return out;
}

}  // namespace m23::testing
