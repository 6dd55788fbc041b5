// Reductions over sets of dims (sum, mean, max) and sum_to (the reverse of broadcasting).
//
// A reduction is brought to the form x (A, R, B) -> out (A, B), x contiguous: the reduced dims
// must be one contiguous block of dims; other sets are permuted (and copied) into that form first.
// Threads split A and B, never R, so every output is summed in one fixed order whatever the thread
// count. A lone long row (A = B = 1) is summed in fixed 16K blocks whose partials are added in
// order — again independent of the thread count.
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "tensor/autograd.h"
#include "tensor/iter.h"
#include "tensor/ops.h"

namespace m23 {
namespace {

constexpr int64_t kBlock = 16384;

struct Plan {
  std::vector<int> perm;  // permutation applied to x (empty if none)
  Shape out_keep;         // output shape with keepdim
  Shape out;              // output shape as requested
  int64_t A = 1, R = 1, B = 1;
};

Plan make_plan(const Tensor& x, std::span<const int> dims, bool keepdim, const char* op) {
  const int nd = x.ndim();
  std::vector<bool> red(static_cast<size_t>(nd), dims.empty());
  for (int d : dims) {
    const int k = normalize_dim(d, nd, op);
    M23_CHECK(!red[static_cast<size_t>(k)] || dims.empty(), "{}: dim {} given twice", op, d);
    red[static_cast<size_t>(k)] = true;
  }
  Plan p;
  for (int i = 0; i < nd; ++i) {
    const bool r = red[static_cast<size_t>(i)];
    p.out_keep.push_back(r ? 1 : x.shape()[i]);
    if (!r || keepdim) p.out.push_back(r ? 1 : x.shape()[i]);
  }
  // Contiguous block of reduced dims [first, last]?
  int first = -1, last = -1;
  for (int i = 0; i < nd; ++i)
    if (red[static_cast<size_t>(i)]) {
      if (first < 0) first = i;
      last = i;
    }
  bool block = first >= 0;
  for (int i = first; block && i <= last; ++i) block = red[static_cast<size_t>(i)];
  if (first < 0) {  // nothing reduced (0-d input)
    p.A = x.numel();
    return p;
  }
  if (!block) {  // kept dims first, then reduced dims
    for (int i = 0; i < nd; ++i)
      if (!red[static_cast<size_t>(i)]) p.perm.push_back(i);
    for (int i = 0; i < nd; ++i)
      if (red[static_cast<size_t>(i)]) p.perm.push_back(i);
    first = nd - static_cast<int>(std::count(red.begin(), red.end(), true));
    last = nd - 1;
  }
  Shape s;
  if (p.perm.empty())
    s = x.shape();
  else
    for (int d : p.perm) s.push_back(x.shape()[d]);
  for (int i = 0; i < nd; ++i) {
    if (i < first)
      p.A *= s[i];
    else if (i <= last)
      p.R *= s[i];
    else
      p.B *= s[i];
  }
  return p;
}

// The (A, R, B) contiguous source for a plan.
Tensor arrange(const Tensor& x, const Plan& p) {
  const Tensor t = p.perm.empty() ? x : x.detach().permute(std::span<const int>(p.perm));
  return t.contiguous();
}

// Sum of x[0..n): 16 independent lanes (vectorised), fixed order.
float row_sum(const float* x, int64_t n) {
  float lane[16] = {};
  int64_t i = 0;
  for (; i + 16 <= n; i += 16)
#pragma omp simd
    for (int j = 0; j < 16; ++j) lane[j] += x[i + j];
  float s = 0.0f;
  for (; i < n; ++i) s += x[i];
  for (int j = 0; j < 16; ++j) s += lane[j];
  return s;
}

// out (A, B) = sum over r of x (A, R, B).
void sum_kernel(const float* x, float* out, int64_t A, int64_t R, int64_t B) {
  if (A * B == 1) {
    const int64_t nb = (R + kBlock - 1) / kBlock;
    if (nb <= 1) {
      out[0] = row_sum(x, R);
      return;
    }
    std::vector<float> part(static_cast<size_t>(nb));
#pragma omp parallel for schedule(static) num_threads(num_threads())
    for (int64_t b = 0; b < nb; ++b)
      part[static_cast<size_t>(b)] = row_sum(x + b * kBlock, std::min(kBlock, R - b * kBlock));
    float s = 0.0f;
    for (float v : part) s += v;
    out[0] = s;
    return;
  }
  const bool par = A * R * B >= iter::kParallelGrain;
  if (B == 1) {
#pragma omp parallel for schedule(static) if (par) num_threads(num_threads())
    for (int64_t a = 0; a < A; ++a) out[a] = row_sum(x + a * R, R);
    return;
  }
  // Columns: accumulate rows of length B; split over (a, column chunk).
  const int64_t cb = 256, nc = (B + cb - 1) / cb;
#pragma omp parallel for collapse(2) schedule(static) if (par) num_threads(num_threads())
  for (int64_t a = 0; a < A; ++a)
    for (int64_t c = 0; c < nc; ++c) {
      const int64_t b0 = c * cb, b1 = std::min(B, b0 + cb);
      float* o = out + a * B;
      for (int64_t b = b0; b < b1; ++b) o[b] = 0.0f;
      for (int64_t r = 0; r < R; ++r) {
        const float* xr = x + (a * R + r) * B;
#pragma omp simd
        for (int64_t b = b0; b < b1; ++b) o[b] += xr[b];
      }
    }
}

// sum (or mean, if is_mean) of x over dims; *keep_shape gets the keepdim output shape and *scale
// the factor applied (1, or 1/R for a mean over R elements).
Tensor reduce_sum(const Tensor& x, std::span<const int> dims, bool keepdim, bool is_mean, Shape* keep_shape,
                  float* scale) {
  const char* op = is_mean ? "mean" : "sum";
  M23_CHECK(x.defined(), "{}: undefined tensor", op);
  const Plan p = make_plan(x, dims, keepdim, op);
  const Tensor src = arrange(x, p);
  Tensor out = Tensor::empty(p.out);
  if (p.A * p.B > 0) {
    if (p.R == 0)
      out.detach().fill_(0.0f);
    else
      sum_kernel(src.data(), out.data(), p.A, p.R, p.B);
  }
  // The mean of nothing is NaN, as in PyTorch.
  *scale =
      is_mean ? (p.R > 0 ? 1.0f / static_cast<float>(p.R) : std::numeric_limits<float>::quiet_NaN()) : 1.0f;
  if (*scale != 1.0f) {
    float* o = out.data();
    for (int64_t i = 0; i < out.numel(); ++i) o[i] *= *scale;
  }
  *keep_shape = p.out_keep;
  return out;
}

struct SumNode final : Node {
  Shape in_shape, keep_shape;
  float scale = 1.0f;  // 1/R for mean
  bool is_mean = false;
  const char* name() const override { return is_mean ? "mean" : "sum"; }
  void backward(const Tensor& g) override {
    Tensor gk = g.reshape(keep_shape).expand(in_shape);
    accumulate(0, scale == 1.0f ? gk : mul(gk, scale));
  }
};

Tensor sum_impl(const Tensor& x, std::span<const int> dims, bool keepdim, bool is_mean) {
  auto node = make_node<SumNode>({&x});
  Shape keep;
  float scale = 1.0f;
  Tensor y = reduce_sum(x, dims, keepdim, is_mean, &keep, &scale);
  if (node) {
    node->in_shape = x.shape();
    node->keep_shape = keep;
    node->scale = scale;
    node->is_mean = is_mean;
    attach(y, node);
  }
  return y;
}

// ---- max ----

struct MaxNode final : Node {
  Plan plan;
  Shape in_shape, permuted_shape;
  std::vector<int64_t> argmax;  // (A, B): index r of the first maximum
  const char* name() const override { return "max"; }
  void backward(const Tensor& g) override {
    const Tensor gc = g.contiguous();
    const float* gp = gc.data();
    Tensor z = Tensor::zeros(permuted_shape);
    float* zp = z.data();
    const int64_t R = plan.R, B = plan.B;
    for (int64_t a = 0; a < plan.A; ++a)
      for (int64_t b = 0; b < B; ++b)
        zp[(a * R + argmax[static_cast<size_t>(a * B + b)]) * B + b] = gp[a * B + b];
    if (plan.perm.empty()) {
      accumulate(0, z.view(in_shape));
    } else {
      std::vector<int> inv(plan.perm.size());
      for (size_t i = 0; i < plan.perm.size(); ++i)
        inv[static_cast<size_t>(plan.perm[i])] = static_cast<int>(i);
      accumulate(0, z.permute(std::span<const int>(inv)));
    }
  }
  void release() override { argmax = {}; }
};

}  // namespace

Tensor sum(const Tensor& x, std::span<const int> dims, bool keepdim) {
  return sum_impl(x, dims, keepdim, false);
}
Tensor sum(const Tensor& x, std::initializer_list<int> dims, bool keepdim) {
  return sum_impl(x, std::span<const int>(dims.begin(), dims.size()), keepdim, false);
}
Tensor sum(const Tensor& x) { return sum_impl(x, {}, false, false); }
Tensor mean(const Tensor& x, std::span<const int> dims, bool keepdim) {
  return sum_impl(x, dims, keepdim, true);
}
Tensor mean(const Tensor& x, std::initializer_list<int> dims, bool keepdim) {
  return sum_impl(x, std::span<const int>(dims.begin(), dims.size()), keepdim, true);
}
Tensor mean(const Tensor& x) { return sum_impl(x, {}, false, true); }

Tensor max(const Tensor& x, std::span<const int> dims, bool keepdim) {
  M23_CHECK(x.defined(), "max: undefined tensor");
  const Plan p = make_plan(x, dims, keepdim, "max");
  M23_CHECK(p.R > 0 || p.A * p.B == 0, "max: reduction over an empty dim of shape {}", x.shape());
  const Tensor src = arrange(x, p);
  Tensor out = Tensor::empty(p.out);
  std::vector<int64_t> idx(static_cast<size_t>(p.A * p.B));
  const float* s = src.data();
  float* o = out.data();
  const int64_t A = p.A, R = p.R, B = p.B;
#pragma omp parallel for schedule(static) if (A * R * B >= iter::kParallelGrain) num_threads(num_threads())
  for (int64_t a = 0; a < A; ++a)
    for (int64_t b = 0; b < B; ++b) {
      float best = s[a * R * B + b];
      int64_t bi = 0;
      for (int64_t r = 1; r < R; ++r) {
        const float v = s[(a * R + r) * B + b];
        if (v > best || (std::isnan(v) && !std::isnan(best))) {  // NaN propagates, as in PyTorch
          best = v;
          bi = r;
        }
      }
      o[a * B + b] = best;
      idx[static_cast<size_t>(a * B + b)] = bi;
    }
  if (auto node = make_node<MaxNode>({&x})) {
    node->plan = p;
    node->in_shape = x.shape();
    node->permuted_shape = src.shape();
    node->argmax = std::move(idx);
    attach(out, node);
  }
  return out;
}

Tensor max(const Tensor& x, std::initializer_list<int> dims, bool keepdim) {
  return max(x, std::span<const int>(dims.begin(), dims.size()), keepdim);
}
Tensor max(const Tensor& x) { return max(x, std::span<const int>(), false); }

Tensor sum_to(const Tensor& g, const Shape& shape) {
  if (g.shape() == shape) return g;
  const int lead = g.ndim() - shape.ndim();
  M23_CHECK(lead >= 0, "sum_to: cannot reduce shape {} to {}", g.shape(), shape);
  std::vector<int> dims;
  for (int i = 0; i < g.ndim(); ++i) {
    if (i < lead) {
      dims.push_back(i);
    } else if (shape[i - lead] == 1 && g.shape()[i] != 1) {
      dims.push_back(i);
    } else {
      M23_CHECK(shape[i - lead] == g.shape()[i], "sum_to: cannot reduce shape {} to {}", g.shape(), shape);
    }
  }
  if (dims.empty()) return g.reshape(shape);
  return sum(g, std::span<const int>(dims), /*keepdim=*/true).reshape(shape);
}

}  // namespace m23
