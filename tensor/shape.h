#pragma once
// Shape: up to kMaxDims extents (or strides), stored inline. Dimensions may be given negative
// (counted from the end) wherever an API takes a dim; normalize_dim() resolves them.
#include <array>
#include <cstdint>
#include <initializer_list>
#include <span>
#include <string>

#include "tensor/error.h"

namespace m23 {

inline constexpr int kMaxDims = 6;

class Shape {
 public:
  Shape() = default;
  Shape(std::initializer_list<int64_t> dims) {
    M23_CHECK(dims.size() <= kMaxDims, "Shape: {} dims, at most {} are supported", dims.size(), kMaxDims);
    for (int64_t d : dims) d_[n_++] = d;
  }
  explicit Shape(std::span<const int64_t> dims) {
    M23_CHECK(dims.size() <= kMaxDims, "Shape: {} dims, at most {} are supported", dims.size(), kMaxDims);
    for (int64_t d : dims) d_[n_++] = d;
  }

  int ndim() const { return n_; }
  int size() const { return n_; }
  bool empty() const { return n_ == 0; }
  int64_t operator[](int i) const { return d_[static_cast<size_t>(i)]; }
  int64_t& operator[](int i) { return d_[static_cast<size_t>(i)]; }
  const int64_t* begin() const { return d_.data(); }
  const int64_t* end() const { return d_.data() + n_; }
  const int64_t* data() const { return d_.data(); }
  int64_t back() const { return d_[static_cast<size_t>(n_ - 1)]; }

  void push_back(int64_t v) {
    M23_CHECK(n_ < kMaxDims, "Shape: more than {} dims", kMaxDims);
    d_[static_cast<size_t>(n_++)] = v;
  }
  void insert(int pos, int64_t v);
  void erase(int pos);

  // Product of the extents (1 for a 0-d shape).
  int64_t numel() const {
    int64_t n = 1;
    for (int i = 0; i < n_; ++i) n *= d_[static_cast<size_t>(i)];
    return n;
  }

  bool operator==(const Shape& o) const {
    if (n_ != o.n_) return false;
    for (int i = 0; i < n_; ++i)
      if (d_[static_cast<size_t>(i)] != o.d_[static_cast<size_t>(i)]) return false;
    return true;
  }
  bool operator!=(const Shape& o) const { return !(*this == o); }

  // "(2, 3, 4)"; "()" for 0-d.
  std::string str() const;

 private:
  std::array<int64_t, kMaxDims> d_{};
  int n_ = 0;
};

using Strides = Shape;

// Row-major (C order) strides of a shape, in elements.
Strides contiguous_strides(const Shape& s);

// NumPy broadcasting of two shapes; throws naming both shapes and `op` if they do not broadcast.
Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op);

// Resolves a possibly negative dim against ndim; throws naming `op` if out of range.
int normalize_dim(int dim, int ndim, const char* op);

}  // namespace m23

template <>
struct fmt::formatter<m23::Shape> : fmt::formatter<std::string> {
  auto format(const m23::Shape& s, format_context& ctx) const {
    return fmt::formatter<std::string>::format(s.str(), ctx);
  }
};
