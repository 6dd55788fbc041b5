#pragma once
// Tensor: an fp32 view (shape, strides, offset) on a shared, 64-byte-aligned Storage, plus the
// autograd state (requires_grad, accumulated grad, producing node). Copying a Tensor is cheap and
// aliases the same data, as in PyTorch. Views (view/reshape/permute/transpose/slice/expand/
// squeeze/unsqueeze) share storage and are differentiable; kernels that need contiguous inputs
// say so and call contiguous().
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tensor/error.h"
#include "tensor/shape.h"

namespace m23 {

class Node;
class Tensor;

// A block of floats from the caching allocator. `version` counts in-place writes, so that a tensor
// saved for backward and modified afterwards is detected instead of giving a wrong gradient.
class Storage {
 public:
  explicit Storage(int64_t numel);
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;

  float* data() { return data_; }
  const float* data() const { return data_; }
  int64_t numel() const { return numel_; }
  uint64_t version() const { return version_; }
  void bump_version() { ++version_; }

 private:
  float* data_ = nullptr;
  int64_t numel_ = 0;
  uint64_t version_ = 0;
};

struct AutogradMeta;

class Tensor {
 public:
  Tensor() = default;  // undefined: defined() is false

  // ---- creation (contiguous, row-major) ----
  static Tensor empty(const Shape& shape);  // uninitialised
  static Tensor zeros(const Shape& shape);
  static Tensor ones(const Shape& shape);
  static Tensor full(const Shape& shape, float value);
  static Tensor scalar(float value);  // 0-d
  // [start, end) in steps of `step` (1-d).
  static Tensor arange(float start, float end, float step = 1.0f);
  static Tensor arange(int64_t n) { return arange(0.0f, static_cast<float>(n)); }
  // Copies shape.numel() floats from `data`.
  static Tensor from_data(const Shape& shape, const float* data);
  static Tensor from_vector(const Shape& shape, const std::vector<float>& values);

  // ---- metadata ----
  bool defined() const { return storage_ != nullptr; }
  const Shape& shape() const { return shape_; }
  const Strides& strides() const { return strides_; }
  int64_t offset() const { return offset_; }
  int ndim() const { return shape_.ndim(); }
  int64_t size(int dim) const;  // dim may be negative
  int64_t numel() const { return shape_.numel(); }
  bool is_contiguous() const;
  // True if the view covers its whole storage, contiguously, from offset 0.
  bool owns_storage() const;
  const std::shared_ptr<Storage>& storage() const { return storage_; }

  // Pointer to element (0, ..., 0). Use with strides(), or only when is_contiguous().
  float* data();
  const float* data() const;

  // ---- element access (for tests and small glue; slow) ----
  float item() const;  // numel() == 1
  float at(std::initializer_list<int64_t> index) const;
  void set(std::initializer_list<int64_t> index, float value);  // in place, no autograd
  std::vector<float> to_vector() const;                         // row-major copy

  // ---- views and copies (differentiable) ----
  Tensor view(const Shape& shape) const;     // contiguous only; one dim may be -1
  Tensor reshape(const Shape& shape) const;  // a view when possible, otherwise a copy
  Tensor flatten() const { return reshape({numel()}); }
  Tensor permute(std::initializer_list<int> dims) const;
  Tensor permute(std::span<const int> dims) const;
  Tensor transpose(int d0, int d1) const;
  Tensor t() const { return transpose(-2, -1); }
  Tensor slice(int dim, int64_t start, int64_t end, int64_t step = 1) const;  // python x[start:end:step]
  Tensor select(int dim, int64_t index) const;                                // x[..., index, ...], drops dim
  Tensor expand(const Shape& shape) const;                                    // size-1 dims -> stride 0
  Tensor squeeze(int dim) const;
  Tensor unsqueeze(int dim) const;
  Tensor contiguous() const;  // *this if already contiguous
  Tensor clone() const;       // always a fresh contiguous copy (differentiable)
  Tensor detach() const;      // same data, no autograd history

  // ---- in-place (not differentiable; refused on tensors that autograd is tracking) ----
  Tensor& fill_(float value);
  Tensor& zero_() { return fill_(0.0f); }
  Tensor& copy_(const Tensor& src);  // src broadcast to this shape
  Tensor& mul_(float s);
  Tensor& add_(const Tensor& other, float alpha = 1.0f);  // this += alpha * other (broadcast)

  // ---- autograd ----
  bool requires_grad() const;
  Tensor& requires_grad_(bool on = true);  // leaves only
  bool is_leaf() const;
  Tensor grad() const;  // undefined until a backward reaches this leaf
  void set_grad(const Tensor& g);
  void zero_grad();  // drops the accumulated gradient
  const std::shared_ptr<Node>& grad_fn() const;
  // Backpropagates from this tensor. `seed` is dL/d(this); it may be omitted for one-element
  // tensors. The graph's saved buffers are freed unless retain_graph.
  void backward() const;
  void backward(const Tensor& seed, bool retain_graph = false) const;

  // ---- internal: construction of views and autograd wiring ----
  Tensor(std::shared_ptr<Storage> storage, const Shape& shape, const Strides& strides, int64_t offset);
  const std::shared_ptr<AutogradMeta>& meta() const { return meta_; }
  AutogradMeta& mutable_meta();  // creates the meta on first use
  // Refuses writes to tensors that autograd is tracking while gradients are recorded.
  void check_inplace(const char* op) const;

 private:
  std::shared_ptr<Storage> storage_;
  Shape shape_;
  Strides strides_;
  int64_t offset_ = 0;
  std::shared_ptr<AutogradMeta> meta_;
};

// "Tensor(2, 3) [[1, 2, 3], [4, 5, 6]]" with at most `max_per_dim` entries per dim ("..." for the
// rest), then ", grad_fn=mul" or ", requires_grad" where it applies. For logs and test messages.
std::string to_string(const Tensor& t, int max_per_dim = 6);

struct AutogradMeta {
  bool requires_grad = false;     // a leaf that wants .grad
  Tensor grad;                    // accumulated dL/dx (leaves)
  std::shared_ptr<Node> grad_fn;  // producer (non-leaves)
};

}  // namespace m23
