#pragma once
// The op table: every differentiable op of tensor/ as cases of one list, each a name, its inputs'
// shapes and kinds, the function, and the kinks to keep its inputs away from. The same list is
// gradient-checked in every input layout by tests/test_ops_table.cpp and timed by
// benchmarks/bench_ops.cpp, so a new op gets its test and its benchmark from one entry here.
//
// Inputs are made from a seed derived from the case's name (the same values on every run and
// machine). A layout makes every input a non-contiguous view holding the same values (transposed
// or strided with an offset), built from a contiguous leaf, as check_gradients wants.
// No doctest here: benchmarks link this too.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "tensor/tensor.h"

namespace m23::testing {

// How an input's values are drawn.
enum class Init {
  kNormal,    // N(0, 1) * scale, kept `margin` away from the case's kinks
  kPositive,  // uniform [0.5, 1.5) * scale (log, sqrt, divisors)
  kDistinct,  // a shuffle of (i - n/2) * 0.1 * scale: no two within 0.1 (max: no near-ties)
  kZeros,     // all 0
  kMask,      // 0 or 1, each with probability 1/2 (conditions and masks)
};

struct Input {
  Shape shape;
  Init init = Init::kNormal;
  float scale = 1.0f;
  bool grad = true;  // gradient-checked (a leaf that requires grad)
};

using OpFn = std::function<Tensor(const std::vector<Tensor>&)>;

struct OpCase {
  std::string name;
  std::vector<Input> inputs;
  OpFn fn;
  // Points where fn is not differentiable in a kNormal input (relu's 0, clamp's bounds): those
  // inputs keep |x - kink| >= margin, beyond the finite differences' step.
  std::vector<float> kinks = {};
  float margin = 0.05f;
  bool views = true;  // false: fn needs contiguous inputs (Tensor::view), checked contiguous only
  // Input shapes for the benchmark (the decoder's sizes), if not the test shapes.
  std::vector<Shape> bench_shapes = {};
};

// Every case, in a fixed order (names unique).
const std::vector<OpCase>& op_cases();

enum class Layout {
  kContiguous,
  kTransposed,  // the last two dims of a leaf swapped back (kStrided where that is contiguous)
  kStrided,     // every other element of a leaf's last dim, from an offset of 1; the rest 1000
};
const char* layout_name(Layout l);

// The values of a case's inputs (contiguous, no grad), at `shapes` (the test shapes if empty).
std::vector<Tensor> make_values(const OpCase& c, const std::vector<Shape>& shapes = {});

// The case in one layout: `leaves` (contiguous; those of grad inputs require grad), `view`, which
// makes each leaf the view that holds the values, and `fn`, the case's function of those views.
struct LaidOut {
  std::vector<Tensor> leaves;
  std::function<std::vector<Tensor>(const std::vector<Tensor>&)> view;
  OpFn fn;
};
LaidOut lay_out(const OpCase& c, Layout layout);

}  // namespace m23::testing
