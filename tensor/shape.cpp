#include "tensor/shape.h"

#include <algorithm>

namespace m23 {

void Shape::insert(int pos, int64_t v) {
  M23_CHECK(n_ < kMaxDims, "Shape: more than {} dims", kMaxDims);
  M23_CHECK(pos >= 0 && pos <= n_, "Shape::insert: position {} outside [0, {}]", pos, n_);
  for (int i = n_; i > pos; --i) d_[static_cast<size_t>(i)] = d_[static_cast<size_t>(i - 1)];
  d_[static_cast<size_t>(pos)] = v;
  ++n_;
}

void Shape::erase(int pos) {
  M23_CHECK(pos >= 0 && pos < n_, "Shape::erase: position {} outside [0, {})", pos, n_);
  for (int i = pos; i + 1 < n_; ++i) d_[static_cast<size_t>(i)] = d_[static_cast<size_t>(i + 1)];
  --n_;
}

std::string Shape::str() const {
  std::string s = "(";
  for (int i = 0; i < n_; ++i) {
    if (i) s += ", ";
    s += std::to_string(d_[static_cast<size_t>(i)]);
  }
  return s + ")";
}

Strides contiguous_strides(const Shape& s) {
  Strides st = s;
  int64_t acc = 1;
  for (int i = s.ndim() - 1; i >= 0; --i) {
    st[i] = acc;
    acc *= std::max<int64_t>(s[i], 1);
  }
  return st;
}

Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op) {
  const int n = std::max(a.ndim(), b.ndim());
  Shape out;
  for (int i = 0; i < n; ++i) {
    const int ia = a.ndim() - n + i, ib = b.ndim() - n + i;
    const int64_t da = ia >= 0 ? a[ia] : 1, db = ib >= 0 ? b[ib] : 1;
    M23_CHECK(da == db || da == 1 || db == 1, "{}: shapes {} and {} do not broadcast (dim {}: {} vs {})", op,
              a, b, i, da, db);
    out.push_back(da == 1 ? db : da);
  }
  return out;
}

int normalize_dim(int dim, int ndim, const char* op) {
  const int d = dim < 0 ? dim + ndim : dim;
  M23_CHECK(d >= 0 && d < std::max(ndim, 1), "{}: dim {} out of range for a {}-d tensor", op, dim, ndim);
  return d;
}

}  // namespace m23
