// Joining, splitting and indexing: concat, stack, split, chunk, index_select, gather.
#include "tensor/autograd.h"
#include "tensor/iter.h"
#include "tensor/ops.h"
#include "tensor/threads.h"

namespace m23 {
namespace {

struct ConcatNode final : Node {
  int dim = 0;
  std::vector<int64_t> offsets;  // start of input i along dim; offsets.back() = total
  const char* name() const override { return "concat"; }
  void backward(const Tensor& g) override {
    for (size_t i = 0; i + 1 < offsets.size(); ++i)
      if (needs_grad(i)) accumulate(i, g.slice(dim, offsets[i], offsets[i + 1]));
  }
};

// x seen as (A, n, B) around `dim`.
struct Around {
  int64_t A = 1, n = 1, B = 1;
};
Around around(const Shape& s, int dim) {
  Around r;
  for (int i = 0; i < s.ndim(); ++i) {
    if (i < dim)
      r.A *= s[i];
    else if (i == dim)
      r.n = s[i];
    else
      r.B *= s[i];
  }
  return r;
}

struct IndexSelectNode final : Node {
  int dim = 0;
  std::vector<int64_t> index;
  const char* name() const override { return "index_select"; }
  void backward(const Tensor& g_in) override {
    const Shape& xs = inputs[0].shape;
    const Tensor g = g_in.contiguous();
    Tensor gx = Tensor::zeros(xs);
    const Around ax = around(xs, dim);
    const int64_t m = static_cast<int64_t>(index.size());
    const float* gp = g.data();
    float* o = gx.data();
    // Repeated indices add up; j runs in order inside one thread, so the sum order is fixed.
#pragma omp parallel for schedule(static) if (ax.A > 1 && g.numel() >= iter::kParallelGrain) \
    num_threads(num_threads())
    for (int64_t a = 0; a < ax.A; ++a)
      for (int64_t j = 0; j < m; ++j) {
        float* dst = o + (a * ax.n + index[static_cast<size_t>(j)]) * ax.B;
        const float* src = gp + (a * m + j) * ax.B;
        for (int64_t b = 0; b < ax.B; ++b) dst[b] += src[b];
      }
    accumulate(0, std::move(gx));
  }
  void release() override { index = {}; }
};

struct GatherNode final : Node {
  std::vector<int64_t> x_offsets;  // for every output element, its source element (row-major in x)
  const char* name() const override { return "gather"; }
  void backward(const Tensor& g_in) override {
    const Tensor g = g_in.contiguous();
    Tensor gx = Tensor::zeros(inputs[0].shape);
    float* o = gx.data();
    const float* gp = g.data();
    for (size_t i = 0; i < x_offsets.size(); ++i) o[x_offsets[i]] += gp[i];
    accumulate(0, std::move(gx));
  }
  void release() override { x_offsets = {}; }
};

}  // namespace

Tensor concat(const std::vector<Tensor>& xs, int dim) {
  M23_CHECK(!xs.empty(), "concat: no tensors");
  for (size_t i = 0; i < xs.size(); ++i) M23_CHECK(xs[i].defined(), "concat: tensor {} is undefined", i);
  const Shape& s0 = xs[0].shape();
  dim = normalize_dim(dim, s0.ndim(), "concat");
  std::vector<int64_t> offsets{0};
  for (size_t i = 0; i < xs.size(); ++i) {
    const Shape& s = xs[i].shape();
    M23_CHECK(s.ndim() == s0.ndim(), "concat: tensor {} has shape {}, tensor 0 has {}", i, s, s0);
    for (int d = 0; d < s.ndim(); ++d)
      M23_CHECK(d == dim || s[d] == s0[d], "concat: tensor {} has shape {}, tensor 0 has {} (dim {} differs)",
                i, s, s0, d);
    offsets.push_back(offsets.back() + s[dim]);
  }
  Shape os = s0;
  os[dim] = offsets.back();
  Tensor out = Tensor::empty(os);
  for (size_t i = 0; i < xs.size(); ++i) {
    if (xs[i].numel() == 0) continue;
    Tensor region = out.slice(dim, offsets[i], offsets[i + 1]);
    iter::assign(region, xs[i]);
  }
  if (auto node = make_node<ConcatNode>(xs)) {
    node->dim = dim;
    node->offsets = std::move(offsets);
    attach(out, node);
  }
  return out;
}

Tensor stack(const std::vector<Tensor>& xs, int dim) {
  M23_CHECK(!xs.empty(), "stack: no tensors");
  for (size_t i = 0; i < xs.size(); ++i) {
    M23_CHECK(xs[i].defined(), "stack: tensor {} is undefined", i);
    M23_CHECK(xs[i].shape() == xs[0].shape(), "stack: tensor {} has shape {}, tensor 0 has {}", i,
              xs[i].shape(), xs[0].shape());
  }
  const int nd = xs[0].ndim() + 1;
  const int d = dim < 0 ? dim + nd : dim;
  M23_CHECK(d >= 0 && d < nd, "stack: dim {} out of range for {}-d inputs", dim, nd - 1);
  std::vector<Tensor> u;
  u.reserve(xs.size());
  for (const Tensor& x : xs) u.push_back(x.unsqueeze(d));
  return concat(u, d);
}

std::vector<Tensor> split(const Tensor& x, std::span<const int64_t> sizes, int dim) {
  M23_CHECK(x.defined(), "split: undefined tensor");
  dim = normalize_dim(dim, x.ndim(), "split");
  int64_t total = 0;
  for (int64_t s : sizes) {
    M23_CHECK(s >= 0, "split: negative piece size {}", s);
    total += s;
  }
  M23_CHECK(total == x.shape()[dim], "split: pieces sum to {} but dim {} of {} has {}", total, dim, x.shape(),
            x.shape()[dim]);
  std::vector<Tensor> out;
  int64_t off = 0;
  for (int64_t s : sizes) {
    out.push_back(x.slice(dim, off, off + s));
    off += s;
  }
  return out;
}

std::vector<Tensor> split(const Tensor& x, std::initializer_list<int64_t> sizes, int dim) {
  return split(x, std::span<const int64_t>(sizes.begin(), sizes.size()), dim);
}

std::vector<Tensor> chunk(const Tensor& x, int64_t n, int dim) {
  M23_CHECK(x.defined(), "chunk: undefined tensor");
  M23_CHECK(n >= 1, "chunk: {} chunks", n);
  dim = normalize_dim(dim, x.ndim(), "chunk");
  const int64_t len = x.shape()[dim], each = (len + n - 1) / n;
  std::vector<int64_t> sizes;
  for (int64_t off = 0; off < len; off += each) sizes.push_back(std::min(each, len - off));
  if (sizes.empty()) sizes.push_back(0);
  return split(x, std::span<const int64_t>(sizes), dim);
}

Tensor index_select(const Tensor& x, int dim, std::span<const int64_t> index) {
  M23_CHECK(x.defined(), "index_select: undefined tensor");
  dim = normalize_dim(dim, x.ndim(), "index_select");
  const int64_t n = x.shape()[dim];
  std::vector<int64_t> idx(index.begin(), index.end());
  for (size_t j = 0; j < idx.size(); ++j) {
    M23_CHECK(idx[j] >= -n && idx[j] < n,
              "index_select: index {} (position {}) out of range for dim {} of size {}", idx[j], j, dim, n);
    if (idx[j] < 0) idx[j] += n;
  }
  const Tensor xc = x.detach().contiguous();
  const Around ax = around(x.shape(), dim);
  Shape os = x.shape();
  os[dim] = static_cast<int64_t>(idx.size());
  Tensor out = Tensor::empty(os);
  const int64_t m = static_cast<int64_t>(idx.size());
  const float* xp = xc.data();
  float* o = out.data();
#pragma omp parallel for collapse(2) schedule(static) if (out.numel() >= iter::kParallelGrain) \
    num_threads(num_threads())
  for (int64_t a = 0; a < ax.A; ++a)
    for (int64_t j = 0; j < m; ++j) {
      const float* src = xp + (a * ax.n + idx[static_cast<size_t>(j)]) * ax.B;
      float* dst = o + (a * m + j) * ax.B;
      for (int64_t b = 0; b < ax.B; ++b) dst[b] = src[b];
    }
  if (auto node = make_node<IndexSelectNode>({&x})) {
    node->dim = dim;
    node->index = std::move(idx);
    attach(out, node);
  }
  return out;
}

Tensor gather(const Tensor& x, int dim, const Shape& index_shape, std::span<const int64_t> index) {
  M23_CHECK(x.defined(), "gather: undefined tensor");
  dim = normalize_dim(dim, x.ndim(), "gather");
  M23_CHECK(index_shape.ndim() == x.ndim(),
            "gather: index of shape {} for an input of shape {} (same ndim needed)", index_shape, x.shape());
  M23_CHECK(static_cast<int64_t>(index.size()) == index_shape.numel(),
            "gather: {} indices for index shape {}", index.size(), index_shape);
  for (int d = 0; d < x.ndim(); ++d)
    M23_CHECK(d == dim || index_shape[d] <= x.shape()[d], "gather: index shape {} exceeds input {} in dim {}",
              index_shape, x.shape(), d);
  const Tensor xc = x.detach().contiguous();
  const Strides xs = contiguous_strides(x.shape());
  Tensor out = Tensor::empty(index_shape);
  std::vector<int64_t> offs(index.size());
  const int nd = x.ndim();
  const int64_t n = x.shape()[dim];
  for (size_t i = 0; i < index.size(); ++i) {
    int64_t rem = static_cast<int64_t>(i), off = 0;
    for (int d = nd - 1; d >= 0; --d) {
      const int64_t c = rem % index_shape[d];
      rem /= index_shape[d];
      if (d == dim) {
        const int64_t v = index[i];
        M23_CHECK(v >= -n && v < n, "gather: index {} at position {} out of range for dim {} of size {}", v,
                  i, dim, n);
        off += (v < 0 ? v + n : v) * xs[d];
      } else {
        off += c * xs[d];
      }
    }
    offs[i] = off;
  }
  const float* xp = xc.data();
  float* o = out.data();
  for (size_t i = 0; i < offs.size(); ++i) o[i] = xp[offs[i]];
  if (auto node = make_node<GatherNode>({&x})) {
    node->x_offsets = std::move(offs);
    attach(out, node);
  }
  return out;
}

}  // namespace m23
