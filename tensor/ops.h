#pragma once
// Differentiable ops on Tensors. Every op accepts strided inputs (views) and returns a fresh
// contiguous tensor; binary ops broadcast (NumPy rules). Each op's forward and backward sit side
// by side in one of tensor/ops_*.cpp, with its saved state as named members of its Node; the unary
// elementwise ops (and the scalar forms) are wrappers of pointwise<Op> (tensor/pointwise.h), where
// each is one struct with its forward, its derivative and what backward saves.
#include <cstdint>
#include <span>
#include <vector>

#include "tensor/tensor.h"

namespace m23 {

class Generator;

// ---- elementwise, broadcasting (ops_elementwise.cpp) ----
Tensor add(const Tensor& a, const Tensor& b);
Tensor sub(const Tensor& a, const Tensor& b);
Tensor mul(const Tensor& a, const Tensor& b);
Tensor div(const Tensor& a, const Tensor& b);
Tensor pow(const Tensor& a, const Tensor& b);  // a > 0 where b is not an integer
Tensor maximum(const Tensor& a, const Tensor& b);
Tensor minimum(const Tensor& a, const Tensor& b);
// Scalar forms (pointwise.h).
Tensor add(const Tensor& a, float s);
Tensor mul(const Tensor& a, float s);
Tensor pow(const Tensor& a, float exponent);
Tensor rsub(float s, const Tensor& a);  // s - a
Tensor rdiv(float s, const Tensor& a);  // s / a
Tensor clamp(const Tensor& a, float lo, float hi);

// ---- elementwise, unary (pointwise.h) ----
Tensor neg(const Tensor& x);
Tensor exp(const Tensor& x);
Tensor log(const Tensor& x);
Tensor sqrt(const Tensor& x);
Tensor rsqrt(const Tensor& x);
Tensor abs(const Tensor& x);
Tensor square(const Tensor& x);
Tensor sin(const Tensor& x);
Tensor cos(const Tensor& x);
Tensor tanh(const Tensor& x);
Tensor sigmoid(const Tensor& x);
Tensor relu(const Tensor& x);
// x > 0 ? x : negative_slope * x (torch.nn.functional.leaky_relu; the gradient at 0 is the slope).
Tensor leaky_relu(const Tensor& x, float negative_slope = 0.01f);
Tensor gelu(const Tensor& x);  // exact erf form, PyTorch's default: x * Phi(x)
Tensor silu(const Tensor& x);  // x * sigmoid(x)

// ---- comparisons and selection (not differentiable in the condition) ----
// 1.0 where the relation holds, else 0.0 (broadcasting). No gradient.
Tensor eq(const Tensor& a, const Tensor& b);
Tensor lt(const Tensor& a, const Tensor& b);
Tensor gt(const Tensor& a, const Tensor& b);
Tensor lt(const Tensor& a, float s);
Tensor gt(const Tensor& a, float s);
// cond != 0 ? a : b, all three broadcast together. Gradients to a and b.
Tensor where(const Tensor& cond, const Tensor& a, const Tensor& b);
// x with `value` where mask != 0 (mask broadcasts to x). Gradient to x where mask == 0.
Tensor masked_fill(const Tensor& x, const Tensor& mask, float value);

// ---- reductions (ops_reduce.cpp) ----
// Over the given dims (negative allowed; empty = all dims).
Tensor sum(const Tensor& x, std::span<const int> dims, bool keepdim = false);
Tensor sum(const Tensor& x, std::initializer_list<int> dims, bool keepdim = false);
Tensor sum(const Tensor& x);  // all elements -> 0-d
Tensor mean(const Tensor& x, std::span<const int> dims, bool keepdim = false);
Tensor mean(const Tensor& x, std::initializer_list<int> dims, bool keepdim = false);
Tensor mean(const Tensor& x);
// Max over dims; the gradient goes to the first maximal element of each reduced group (as
// torch.max(dim) does).
Tensor max(const Tensor& x, std::initializer_list<int> dims, bool keepdim = false);
Tensor max(const Tensor& x, std::span<const int> dims, bool keepdim = false);
Tensor max(const Tensor& x);
// Sums a broadcast gradient back to `shape` (the reverse of expand).
Tensor sum_to(const Tensor& g, const Shape& shape);

// ---- linear algebra (ops_matmul.cpp) ----
// a (..., M, K) @ b (..., K, N) -> (..., M, N); batch dims broadcast; 1-d operands as in NumPy.
// Transposed views are passed to the GEMM kernel as transposes (no copy).
Tensor matmul(const Tensor& a, const Tensor& b);
// x (..., K) @ w^T + b: w (N, K) as in torch.nn.Linear, b (N) or undefined.
Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b = Tensor());
// linear(gelu(h), w, b), the same numbers, but backward keeps only h (not GELU's output as well):
// the output of the GELU is recomputed for dW. A Transformer FFN without dropout between the two.
Tensor gelu_linear(const Tensor& h, const Tensor& w, const Tensor& b = Tensor());

// ---- normalisation and softmax (ops_nn.cpp) ----
Tensor softmax(const Tensor& x, int dim = -1);
Tensor log_softmax(const Tensor& x, int dim = -1);
// Over the last dim; weight, bias (D) may be undefined.
Tensor layer_norm(const Tensor& x, const Tensor& weight, const Tensor& bias, float eps = 1e-5f);
// Zeroes elements with probability p and scales the rest by 1/(1-p) when training; the mask comes
// from the counter-based generator, so it is the same for a seed whatever the thread count, and is
// regenerated (not stored) in backward.
Tensor dropout(const Tensor& x, float p, bool training, Generator& gen);
// The mean of (pred - target)^2 over the valid entries: those where mask (broadcast to pred) is
// nonzero. mask may be undefined (plain MSE). 0, with zero gradients, if no entry is valid.
Tensor masked_mse(const Tensor& pred, const Tensor& target, const Tensor& mask = Tensor());

// ---- joining, splitting, indexing (ops_shape.cpp) ----
Tensor concat(const std::vector<Tensor>& xs, int dim);
Tensor stack(const std::vector<Tensor>& xs, int dim);
// Views of consecutive pieces along dim with the given sizes (they must sum to size(dim)).
std::vector<Tensor> split(const Tensor& x, std::span<const int64_t> sizes, int dim);
std::vector<Tensor> split(const Tensor& x, std::initializer_list<int64_t> sizes, int dim);
std::vector<Tensor> chunk(const Tensor& x, int64_t n, int dim);
// Rows of x along dim picked by index (any length, repeats allowed).
Tensor index_select(const Tensor& x, int dim, std::span<const int64_t> index);
// out[i][j][k] = x[i][index[i][j][k]][k] for dim 1 (torch.gather); index has x's ndim and is
// given row-major with shape `index_shape`.
Tensor gather(const Tensor& x, int dim, const Shape& index_shape, std::span<const int64_t> index);

// ---- operators ----
inline Tensor operator+(const Tensor& a, const Tensor& b) { return add(a, b); }
inline Tensor operator-(const Tensor& a, const Tensor& b) { return sub(a, b); }
inline Tensor operator*(const Tensor& a, const Tensor& b) { return mul(a, b); }
inline Tensor operator/(const Tensor& a, const Tensor& b) { return div(a, b); }
inline Tensor operator-(const Tensor& a) { return neg(a); }
inline Tensor operator+(const Tensor& a, float s) { return add(a, s); }
inline Tensor operator+(float s, const Tensor& a) { return add(a, s); }
inline Tensor operator-(const Tensor& a, float s) { return add(a, -s); }
inline Tensor operator-(float s, const Tensor& a) { return rsub(s, a); }
inline Tensor operator*(const Tensor& a, float s) { return mul(a, s); }
inline Tensor operator*(float s, const Tensor& a) { return mul(a, s); }
inline Tensor operator/(const Tensor& a, float s) { return mul(a, 1.0f / s); }
inline Tensor operator/(float s, const Tensor& a) { return rdiv(s, a); }

}  // namespace m23
