#include "tensor/tensor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>

#include "tensor/autograd.h"
#include "tensor/iter.h"
#include "tensor/memory.h"
#include "tensor/ops.h"

namespace m23 {

// ---------------------------------------------------------------------------------------------
// Storage

Storage::Storage(int64_t numel) : numel_(numel) {
  M23_CHECK(numel >= 0, "Storage: negative size {}", numel);
  data_ = static_cast<float*>(memory::allocate(static_cast<size_t>(numel) * sizeof(float)));
}

Storage::~Storage() { memory::deallocate(data_, static_cast<size_t>(numel_) * sizeof(float)); }

// ---------------------------------------------------------------------------------------------
// Construction

Tensor::Tensor(std::shared_ptr<Storage> storage, const Shape& shape, const Strides& strides, int64_t offset)
    : storage_(std::move(storage)), shape_(shape), strides_(strides), offset_(offset) {}

Tensor Tensor::empty(const Shape& shape) {
  for (int64_t d : shape) M23_CHECK(d >= 0, "Tensor::empty: negative extent in shape {}", shape);
  return Tensor(std::make_shared<Storage>(shape.numel()), shape, contiguous_strides(shape), 0);
}

Tensor Tensor::zeros(const Shape& shape) { return full(shape, 0.0f); }
Tensor Tensor::ones(const Shape& shape) { return full(shape, 1.0f); }
Tensor Tensor::scalar(float value) { return full(Shape{}, value); }

Tensor Tensor::full(const Shape& shape, float value) {
  Tensor t = empty(shape);
  float* p = t.data();
  const int64_t n = t.numel();
  if (value == 0.0f) {
    std::memset(p, 0, static_cast<size_t>(n) * sizeof(float));
  } else {
#pragma omp parallel for simd schedule(static) if (n >= iter::kParallelGrain) num_threads(num_threads())
    for (int64_t i = 0; i < n; ++i) p[i] = value;
  }
  return t;
}

Tensor Tensor::arange(float start, float end, float step) {
  M23_CHECK(step != 0.0f, "arange: step must be non-zero");
  const double n = std::ceil((static_cast<double>(end) - start) / step);
  Tensor t = empty({std::max<int64_t>(0, static_cast<int64_t>(n))});
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = static_cast<float>(start + static_cast<double>(i) * step);
  return t;
}

Tensor Tensor::from_data(const Shape& shape, const float* data) {
  Tensor t = empty(shape);
  if (t.numel()) std::memcpy(t.data(), data, static_cast<size_t>(t.numel()) * sizeof(float));
  return t;
}

Tensor Tensor::from_vector(const Shape& shape, const std::vector<float>& values) {
  M23_CHECK(static_cast<int64_t>(values.size()) == shape.numel(),
            "Tensor::from_vector: {} values for shape {} ({} elements)", values.size(), shape, shape.numel());
  return from_data(shape, values.data());
}

// ---------------------------------------------------------------------------------------------
// Metadata and access

int64_t Tensor::size(int dim) const { return shape_[normalize_dim(dim, ndim(), "size")]; }

bool Tensor::is_contiguous() const {
  int64_t expect = 1;
  for (int i = ndim() - 1; i >= 0; --i) {
    if (shape_[i] == 1) continue;
    if (strides_[i] != expect) return false;
    expect *= shape_[i];
  }
  return true;
}

bool Tensor::owns_storage() const {
  return defined() && offset_ == 0 && is_contiguous() && storage_->numel() == numel();
}

float* Tensor::data() {
  M23_CHECK(defined(), "data(): undefined tensor");
  return storage_->data() + offset_;
}

const float* Tensor::data() const {
  M23_CHECK(defined(), "data(): undefined tensor");
  return storage_->data() + offset_;
}

float Tensor::item() const {
  M23_CHECK(defined() && numel() == 1, "item(): tensor of shape {} has {} elements, expected 1", shape_,
            defined() ? numel() : 0);
  return *data();
}

namespace {
int64_t element_offset(const Tensor& t, std::initializer_list<int64_t> index, const char* op) {
  M23_CHECK(static_cast<int>(index.size()) == t.ndim(), "{}: {} indices for a tensor of shape {}", op,
            index.size(), t.shape());
  int64_t off = 0;
  int d = 0;
  for (int64_t i : index) {
    const int64_t n = t.shape()[d];
    const int64_t j = i < 0 ? i + n : i;
    M23_CHECK(j >= 0 && j < n, "{}: index {} out of range for dim {} of shape {}", op, i, d, t.shape());
    off += j * t.strides()[d];
    ++d;
  }
  return off;
}
}  // namespace

float Tensor::at(std::initializer_list<int64_t> index) const {
  return data()[element_offset(*this, index, "at")];
}

void Tensor::set(std::initializer_list<int64_t> index, float value) {
  check_inplace("set");
  data()[element_offset(*this, index, "set")] = value;
  storage_->bump_version();
}

std::vector<float> Tensor::to_vector() const {
  std::vector<float> v(static_cast<size_t>(numel()));
  if (!v.empty()) iter::copy_into(v.data(), *this);
  return v;
}

// ---------------------------------------------------------------------------------------------
// Differentiable views. Each view op records a node whose backward maps the gradient back to the
// base's shape: reshape back, inverse permutation, scatter into a zero tensor, or sum over the
// expanded dims.

namespace {

struct ReshapeNode final : Node {
  Shape in_shape;
  const char* name() const override { return "reshape"; }
  void backward(const Tensor& g) override { accumulate(0, g.reshape(in_shape)); }
};

struct PermuteNode final : Node {
  std::vector<int> inverse;
  const char* name() const override { return "permute"; }
  void backward(const Tensor& g) override { accumulate(0, g.permute(std::span<const int>(inverse))); }
};

struct SliceNode final : Node {
  Shape in_shape;
  int dim = 0;
  int64_t start = 0, end = 0, step = 1;
  const char* name() const override { return "slice"; }
  void backward(const Tensor& g) override {
    Tensor z = Tensor::zeros(in_shape);
    Tensor region = z.slice(dim, start, end, step);
    iter::assign(region, g);
    accumulate(0, std::move(z));
  }
};

struct ExpandNode final : Node {
  Shape in_shape;
  const char* name() const override { return "expand"; }
  void backward(const Tensor& g) override { accumulate(0, sum_to(g, in_shape)); }
};

struct CloneNode final : Node {
  const char* name() const override { return "clone"; }
  void backward(const Tensor& g) override { accumulate(0, g); }
};

}  // namespace

Tensor Tensor::view(const Shape& shape) const {
  M23_CHECK(defined(), "view: undefined tensor");
  Shape s = shape;
  int infer = -1;
  int64_t known = 1;
  for (int i = 0; i < s.ndim(); ++i) {
    if (s[i] == -1) {
      M23_CHECK(infer < 0, "view: more than one -1 in {}", shape);
      infer = i;
    } else {
      M23_CHECK(s[i] >= 0, "view: negative extent in {}", shape);
      known *= s[i];
    }
  }
  if (infer >= 0) {
    M23_CHECK(known > 0 && numel() % known == 0, "view: cannot infer -1 in {} for {} elements", shape,
              numel());
    s[infer] = numel() / known;
  }
  M23_CHECK(s.numel() == numel(), "view: shape {} ({} elements) does not match {} ({} elements)", s,
            s.numel(), shape_, numel());
  M23_CHECK(is_contiguous(), "view: tensor of shape {} is not contiguous; use reshape() (which copies)",
            shape_);
  Tensor out(storage_, s, contiguous_strides(s), offset_);
  if (auto node = make_node<ReshapeNode>({this})) {
    node->in_shape = shape_;
    attach(out, node);
  }
  return out;
}

Tensor Tensor::reshape(const Shape& shape) const {
  if (is_contiguous()) return view(shape);
  return contiguous().view(shape);
}

Tensor Tensor::permute(std::initializer_list<int> dims) const {
  return permute(std::span<const int>(dims.begin(), dims.size()));
}

Tensor Tensor::permute(std::span<const int> dims) const {
  M23_CHECK(static_cast<int>(dims.size()) == ndim(), "permute: {} dims given for a tensor of shape {}",
            dims.size(), shape_);
  std::vector<int> p(dims.size()), inv(dims.size(), -1);
  for (size_t i = 0; i < dims.size(); ++i) {
    p[i] = normalize_dim(dims[i], ndim(), "permute");
    M23_CHECK(inv[static_cast<size_t>(p[i])] < 0, "permute: dim {} repeated", p[i]);
    inv[static_cast<size_t>(p[i])] = static_cast<int>(i);
  }
  Shape s, st;
  for (int d : p) {
    s.push_back(shape_[d]);
    st.push_back(strides_[d]);
  }
  Tensor out(storage_, s, st, offset_);
  if (auto node = make_node<PermuteNode>({this})) {
    node->inverse = inv;
    attach(out, node);
  }
  return out;
}

Tensor Tensor::transpose(int d0, int d1) const {
  d0 = normalize_dim(d0, ndim(), "transpose");
  d1 = normalize_dim(d1, ndim(), "transpose");
  std::vector<int> p(static_cast<size_t>(ndim()));
  std::iota(p.begin(), p.end(), 0);
  std::swap(p[static_cast<size_t>(d0)], p[static_cast<size_t>(d1)]);
  return permute(std::span<const int>(p));
}

Tensor Tensor::slice(int dim, int64_t start, int64_t end, int64_t step) const {
  dim = normalize_dim(dim, ndim(), "slice");
  M23_CHECK(step > 0, "slice: step must be positive (got {})", step);
  const int64_t n = shape_[dim];
  auto clampi = [n](int64_t i) { return std::clamp<int64_t>(i < 0 ? i + n : i, 0, n); };
  start = clampi(start);
  end = std::max(clampi(end), start);
  Shape s = shape_, st = strides_;
  s[dim] = (end - start + step - 1) / step;
  st[dim] = strides_[dim] * step;
  Tensor out(storage_, s, st, offset_ + start * strides_[dim]);
  if (auto node = make_node<SliceNode>({this})) {
    node->in_shape = shape_;
    node->dim = dim;
    node->start = start;
    node->end = end;
    node->step = step;
    attach(out, node);
  }
  return out;
}

Tensor Tensor::select(int dim, int64_t index) const {
  dim = normalize_dim(dim, ndim(), "select");
  const int64_t n = shape_[dim];
  const int64_t i = index < 0 ? index + n : index;
  M23_CHECK(i >= 0 && i < n, "select: index {} out of range for dim {} of shape {}", index, dim, shape_);
  return slice(dim, i, i + 1).squeeze(dim);
}

Tensor Tensor::expand(const Shape& shape) const {
  M23_CHECK(shape.ndim() >= ndim(), "expand: cannot expand shape {} to {}", shape_, shape);
  const int lead = shape.ndim() - ndim();
  Shape s, st;
  for (int i = 0; i < shape.ndim(); ++i) {
    const int j = i - lead;
    if (j < 0) {
      M23_CHECK(shape[i] >= 0, "expand: new leading dim {} of {} must be given", i, shape);
      s.push_back(shape[i]);
      st.push_back(0);
    } else {
      const int64_t want = shape[i] == -1 ? shape_[j] : shape[i];
      M23_CHECK(shape_[j] == want || shape_[j] == 1, "expand: cannot expand shape {} to {} (dim {})", shape_,
                shape, i);
      s.push_back(want);
      st.push_back(shape_[j] == want ? strides_[j] : 0);
    }
  }
  if (s == shape_) return *this;
  Tensor out(storage_, s, st, offset_);
  if (auto node = make_node<ExpandNode>({this})) {
    node->in_shape = shape_;
    attach(out, node);
  }
  return out;
}

namespace {
// A view with the given shape/strides on t's storage, recording a reshape node (used by
// squeeze/unsqueeze, which never need a copy).
Tensor restride(const Tensor& t, const Shape& s, const Strides& st) {
  Tensor out(t.storage(), s, st, t.offset());
  if (auto node = make_node<ReshapeNode>({&t})) {
    node->in_shape = t.shape();
    attach(out, node);
  }
  return out;
}
}  // namespace

Tensor Tensor::squeeze(int dim) const {
  dim = normalize_dim(dim, ndim(), "squeeze");
  if (shape_[dim] != 1) return *this;
  Shape s = shape_, st = strides_;
  s.erase(dim);
  st.erase(dim);
  return restride(*this, s, st);
}

Tensor Tensor::unsqueeze(int dim) const {
  const int nd = ndim() + 1;
  dim = dim < 0 ? dim + nd : dim;
  M23_CHECK(dim >= 0 && dim < nd, "unsqueeze: dim out of range for shape {}", shape_);
  Shape s = shape_, st = strides_;
  const int64_t stride = dim < ndim() ? strides_[dim] * shape_[dim] : 1;
  s.insert(dim, 1);
  st.insert(dim, stride);
  return restride(*this, s, st);
}

Tensor Tensor::contiguous() const {
  M23_CHECK(defined(), "contiguous: undefined tensor");
  if (is_contiguous()) return *this;
  return clone();
}

Tensor Tensor::clone() const {
  M23_CHECK(defined(), "clone: undefined tensor");
  Tensor out = empty(shape_);
  if (numel()) iter::copy_into(out.data(), *this);
  if (auto node = make_node<CloneNode>({this})) attach(out, node);
  return out;
}

Tensor Tensor::detach() const { return Tensor(storage_, shape_, strides_, offset_); }

// ---------------------------------------------------------------------------------------------
// In-place (no autograd)

void Tensor::check_inplace(const char* op) const {
  M23_CHECK(defined(), "{}: undefined tensor", op);
  M23_CHECK(!(GradMode::enabled() && requires_grad()),
            "{}: in-place write to a tensor that requires grad while gradients are recorded (wrap it in "
            "NoGradGuard, or write to detach())",
            op);
  for (int i = 0; i < ndim(); ++i)
    M23_CHECK(!(strides_[i] == 0 && shape_[i] > 1), "{}: cannot write into an expanded view of shape {}", op,
              shape_);
}

Tensor& Tensor::fill_(float value) {
  check_inplace("fill_");
  iter::assign(*this, Tensor::scalar(value));
  storage_->bump_version();
  return *this;
}

Tensor& Tensor::copy_(const Tensor& src) {
  check_inplace("copy_");
  M23_CHECK(src.defined(), "copy_: undefined source");
  // A source overlapping the destination would be read while written: copy it first.
  const Tensor s = src.storage() == storage_ ? src.detach().clone() : src;
  iter::assign(*this, s);
  storage_->bump_version();
  return *this;
}

Tensor& Tensor::mul_(float s) {
  check_inplace("mul_");
  Tensor self = detach();
  iter::assign(self, detach() * s);
  storage_->bump_version();
  return *this;
}

Tensor& Tensor::add_(const Tensor& other, float alpha) {
  check_inplace("add_");
  M23_CHECK(other.defined(), "add_: undefined operand");
  const Tensor o = other.storage() == storage_ ? other.detach().clone() : other;
  iter::assign(*this, o, /*accumulate=*/true, alpha);
  storage_->bump_version();
  return *this;
}

// ---------------------------------------------------------------------------------------------
// Autograd accessors

AutogradMeta& Tensor::mutable_meta() {
  if (!meta_) meta_ = std::make_shared<AutogradMeta>();
  return *meta_;
}

bool Tensor::requires_grad() const { return meta_ && (meta_->requires_grad || meta_->grad_fn); }

Tensor& Tensor::requires_grad_(bool on) {
  M23_CHECK(defined(), "requires_grad_: undefined tensor");
  M23_CHECK(!(meta_ && meta_->grad_fn),
            "requires_grad_: only leaf tensors can be flagged (this one is the "
            "output of '{}'); use detach() first",
            meta_->grad_fn->name());
  mutable_meta().requires_grad = on;
  return *this;
}

bool Tensor::is_leaf() const { return !(meta_ && meta_->grad_fn); }

Tensor Tensor::grad() const { return meta_ ? meta_->grad : Tensor(); }

void Tensor::set_grad(const Tensor& g) {
  M23_CHECK(!g.defined() || g.shape() == shape_, "set_grad: gradient of shape {} for a tensor of shape {}",
            g.defined() ? g.shape() : Shape{}, shape_);
  mutable_meta().grad = g;
}

void Tensor::zero_grad() {
  if (meta_) meta_->grad = Tensor();
}

const std::shared_ptr<Node>& Tensor::grad_fn() const {
  static const std::shared_ptr<Node> none;
  return meta_ ? meta_->grad_fn : none;
}

namespace {
void append_values(std::string& out, const Tensor& t, int dim, int64_t offset, int max_per_dim) {
  if (dim == t.ndim()) {
    out += fmt::format("{:.6g}", t.storage()->data()[offset]);
    return;
  }
  out += '[';
  const int64_t n = t.shape()[dim];
  for (int64_t i = 0; i < n; ++i) {
    if (i) out += ", ";
    if (i == max_per_dim && n > max_per_dim + 1) {
      out += "...";
      i = n - 2;  // then the last one
      continue;
    }
    append_values(out, t, dim + 1, offset + i * t.strides()[dim], max_per_dim);
  }
  out += ']';
}
}  // namespace

std::string to_string(const Tensor& t, int max_per_dim) {
  if (!t.defined()) return "Tensor(undefined)";
  std::string s = "Tensor" + t.shape().str() + " ";
  append_values(s, t, 0, t.offset(), max_per_dim);
  if (t.grad_fn())
    s += fmt::format(", grad_fn={}", t.grad_fn()->name());
  else if (t.requires_grad())
    s += ", requires_grad";
  return s;
}

void Tensor::backward() const { run_backward(*this, Tensor(), false); }
void Tensor::backward(const Tensor& seed, bool retain_graph) const {
  run_backward(*this, seed, retain_graph);
}

}  // namespace m23
