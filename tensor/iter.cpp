#include "tensor/iter.h"

#include <cstring>

namespace m23::iter {

Strides broadcast_strides(const Tensor& t, const Shape& shape, const char* op) {
  const int n = shape.ndim(), tn = t.ndim();
  M23_CHECK(tn <= n, "{}: cannot broadcast shape {} to {}", op, t.shape(), shape);
  Strides st;
  for (int i = 0; i < n; ++i) {
    const int ti = i - (n - tn);
    if (ti < 0) {
      st.push_back(0);
      continue;
    }
    const int64_t d = t.shape()[ti];
    M23_CHECK(d == shape[i] || d == 1, "{}: cannot broadcast shape {} to {}", op, t.shape(), shape);
    st.push_back(d == shape[i] ? t.strides()[ti] : 0);
  }
  return st;
}

Layout coalesce(const Shape& shape, const Strides& out_strides, const Strides* in_strides, int nin) {
  Layout L;
  const int nops = nin + 1;
  auto stride_of = [&](int op, int d) { return op == 0 ? out_strides[d] : in_strides[op - 1][d]; };
  // Keep the dims of extent != 1, outermost first.
  for (int d = 0; d < shape.ndim(); ++d) {
    if (shape[d] == 1) continue;
    L.shape[L.ndim] = shape[d];
    for (int op = 0; op < nops; ++op) L.strides[op][L.ndim] = stride_of(op, d);
    ++L.ndim;
  }
  // Merge dim i into the dim after it when every operand steps through both as one.
  int w = 0;  // last written dim
  for (int d = 1; d < L.ndim; ++d) {
    bool mergeable = true;
    for (int op = 0; op < nops; ++op)
      if (L.strides[op][w] != L.strides[op][d] * L.shape[d]) mergeable = false;
    if (mergeable) {
      L.shape[w] *= L.shape[d];
      for (int op = 0; op < nops; ++op) L.strides[op][w] = L.strides[op][d];
    } else {
      ++w;
      L.shape[w] = L.shape[d];
      for (int op = 0; op < nops; ++op) L.strides[op][w] = L.strides[op][d];
    }
  }
  if (L.ndim > 0) L.ndim = w + 1;
  return L;
}

void assign(Tensor& dst, const Tensor& src, bool accumulate, float alpha) {
  const Strides s = broadcast_strides(src, dst.shape(), accumulate ? "add_" : "copy_");
  const Layout L = coalesce(dst.shape(), dst.strides(), &s, 1);
  const int64_t ost = out_inner_stride(L);
  for_each_row<1>(
      L, dst.data(), {src.data()},
      [&](float* o, const std::array<const float*, 1>& p, const std::array<int64_t, 1>& st, int64_t n) {
        const float* x = p[0];
        if (!accumulate) {
          if (ost == 1 && st[0] == 1) {
#pragma omp simd
            for (int64_t i = 0; i < n; ++i) o[i] = x[i];
          } else {
            for (int64_t i = 0; i < n; ++i) o[i * ost] = x[i * st[0]];
          }
        } else if (ost == 1 && st[0] == 1) {
#pragma omp simd
          for (int64_t i = 0; i < n; ++i) o[i] += alpha * x[i];
        } else {
          for (int64_t i = 0; i < n; ++i) o[i * ost] += alpha * x[i * st[0]];
        }
      });
}

void copy_into(float* dst, const Tensor& src) {
  const Strides s = src.strides();
  const Layout L = coalesce(src.shape(), contiguous_strides(src.shape()), &s, 1);
  for_each_row<1>(
      L, dst, {src.data()},
      [&](float* o, const std::array<const float*, 1>& p, const std::array<int64_t, 1>& st, int64_t n) {
        const float* x = p[0];
        if (st[0] == 1) {
          std::memcpy(o, x, static_cast<size_t>(n) * sizeof(float));
        } else {
          for (int64_t i = 0; i < n; ++i) o[i] = x[i * st[0]];
        }
      });
}

}  // namespace m23::iter
