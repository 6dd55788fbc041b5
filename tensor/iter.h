#pragma once
// Elementwise loops over strided, broadcast operands writing a contiguous output.
//
// The output has shape S and is contiguous. Each input is a view broadcast to S (stride 0 on
// broadcast dims). Dimensions are coalesced first (adjacent dims that are contiguous for every
// operand merge, size-1 dims drop), so a contiguous or row-broadcast case becomes a single loop
// or rows of a tight inner loop that GCC vectorises. Rows are split across OpenMP threads; every
// output element is computed by exactly one thread, so results do not depend on the thread count.
#include <omp.h>

#include <algorithm>
#include <array>
#include <cstdint>

#include "tensor/tensor.h"
#include "tensor/threads.h"

// Inlines the elementwise functor into the row loop so that it vectorises (GCC otherwise keeps a
// large functor, such as GELU's derivative, as a call per element).
#define M23_FLATTEN __attribute__((flatten))

namespace m23::iter {

inline constexpr int64_t kParallelGrain = 1 << 15;  // elements below which a loop stays serial

// A coalesced iteration space: `ndim` dims, the last one innermost; strides in elements for the
// output (index 0) and up to 3 inputs.
struct Layout {
  int ndim = 0;
  int64_t shape[kMaxDims]{};
  int64_t strides[4][kMaxDims]{};
  int64_t rows() const {
    int64_t r = 1;
    for (int i = 0; i + 1 < ndim; ++i) r *= shape[i];
    return r;
  }
  int64_t inner() const { return ndim ? shape[ndim - 1] : 1; }
};

// Strides of `t` broadcast to `shape` (0 on broadcast dims); throws naming op if incompatible.
Strides broadcast_strides(const Tensor& t, const Shape& shape, const char* op);
// Builds the coalesced layout of an output with `out_strides` (contiguous_strides(shape) for a
// fresh output) and `nin` input stride sets, all over `shape`.
Layout coalesce(const Shape& shape, const Strides& out_strides, const Strides* in_strides, int nin);

// Calls row(out, ins, inner_strides, n) for every innermost row. `out` points at the row start of
// the output, ins[k] at input k's row start, inner_strides[k] is input k's stride along the row.
// The output's own stride along the row is out_inner_stride(L) (1 for a contiguous output).
template <int NIN, class RowFn>
void for_each_row(const Layout& L, float* out, const std::array<const float*, NIN>& in, RowFn&& row) {
  const int64_t rows = L.rows(), n = L.inner();
  const int nd = L.ndim;
  std::array<int64_t, NIN> inner{};
  for (int k = 0; k < NIN; ++k) inner[k] = nd ? L.strides[k + 1][nd - 1] : 0;
  const int64_t ost = nd ? L.strides[0][nd - 1] : 1;
  auto do_row = [&](int64_t r) {
    // Decompose the row index into outer coordinates (row-major over dims 0..nd-2).
    std::array<const float*, NIN> p = in;
    int64_t rem = r, out_off = 0;
    for (int d = nd - 2; d >= 0; --d) {
      const int64_t c = rem % L.shape[d];
      rem /= L.shape[d];
      out_off += c * L.strides[0][d];
      for (int k = 0; k < NIN; ++k) p[k] += c * L.strides[k + 1][d];
    }
    row(out + out_off, p, inner, n);
  };
  if (rows * n >= kParallelGrain && rows > 1) {
#pragma omp parallel for schedule(static) num_threads(m23::num_threads())
    for (int64_t r = 0; r < rows; ++r) do_row(r);
  } else if (rows == 1 && n >= kParallelGrain) {
    // One long row: split it in chunks (each element still computed by one thread).
    const int64_t chunk = 8192;
    const int64_t nchunks = (n + chunk - 1) / chunk;
#pragma omp parallel for schedule(static) num_threads(m23::num_threads())
    for (int64_t c = 0; c < nchunks; ++c) {
      std::array<const float*, NIN> p = in;
      for (int k = 0; k < NIN; ++k) p[k] += c * chunk * inner[k];
      row(out + c * chunk * ost, p, inner, std::min(chunk, n - c * chunk));
    }
  } else {
    for (int64_t r = 0; r < rows; ++r) do_row(r);
  }
}

// out = f(a) elementwise; a any strides. Returns a contiguous tensor of a's shape.
template <class F>
Tensor map_unary(const Tensor& a, F f) {
  Tensor out = Tensor::empty(a.shape());
  const Strides s = a.strides();
  const Layout L = coalesce(a.shape(), contiguous_strides(a.shape()), &s, 1);
  for_each_row<1>(L, out.data(), {a.data()},
                  [&](float* o, const std::array<const float*, 1>& p, const std::array<int64_t, 1>& st,
                      int64_t n) M23_FLATTEN {
                    const float* x = p[0];
                    if (st[0] == 1) {
#pragma omp simd
                      for (int64_t i = 0; i < n; ++i) o[i] = f(x[i]);
                    } else {
                      for (int64_t i = 0; i < n; ++i) o[i] = f(x[i * st[0]]);
                    }
                  });
  return out;
}

// out = f(a, b) elementwise with broadcasting to `shape`.
template <class F>
Tensor map_binary(const Tensor& a, const Tensor& b, const Shape& shape, const char* op, F f) {
  Tensor out = Tensor::empty(shape);
  const Strides s[2] = {broadcast_strides(a, shape, op), broadcast_strides(b, shape, op)};
  const Layout L = coalesce(shape, contiguous_strides(shape), s, 2);
  for_each_row<2>(L, out.data(), {a.data(), b.data()},
                  [&](float* o, const std::array<const float*, 2>& p, const std::array<int64_t, 2>& st,
                      int64_t n) M23_FLATTEN {
                    const float *x = p[0], *y = p[1];
                    if (st[0] == 1 && st[1] == 1) {
#pragma omp simd
                      for (int64_t i = 0; i < n; ++i) o[i] = f(x[i], y[i]);
                    } else if (st[0] == 1 && st[1] == 0) {
                      const float yv = y[0];
#pragma omp simd
                      for (int64_t i = 0; i < n; ++i) o[i] = f(x[i], yv);
                    } else if (st[0] == 0 && st[1] == 1) {
                      const float xv = x[0];
#pragma omp simd
                      for (int64_t i = 0; i < n; ++i) o[i] = f(xv, y[i]);
                    } else {
                      for (int64_t i = 0; i < n; ++i) o[i] = f(x[i * st[0]], y[i * st[1]]);
                    }
                  });
  return out;
}

// out = f(a, b, c) elementwise with broadcasting to `shape`.
template <class F>
Tensor map_ternary(const Tensor& a, const Tensor& b, const Tensor& c, const Shape& shape, const char* op,
                   F f) {
  Tensor out = Tensor::empty(shape);
  const Strides s[3] = {broadcast_strides(a, shape, op), broadcast_strides(b, shape, op),
                        broadcast_strides(c, shape, op)};
  const Layout L = coalesce(shape, contiguous_strides(shape), s, 3);
  for_each_row<3>(L, out.data(), {a.data(), b.data(), c.data()},
                  [&](float* o, const std::array<const float*, 3>& p, const std::array<int64_t, 3>& st,
                      int64_t n) M23_FLATTEN {
                    if (st[0] == 1 && st[1] == 1 && st[2] == 1) {
#pragma omp simd
                      for (int64_t i = 0; i < n; ++i) o[i] = f(p[0][i], p[1][i], p[2][i]);
                    } else {
                      for (int64_t i = 0; i < n; ++i)
                        o[i] = f(p[0][i * st[0]], p[1][i * st[1]], p[2][i * st[2]]);
                    }
                  });
  return out;
}

inline int64_t out_inner_stride(const Layout& L) { return L.ndim ? L.strides[0][L.ndim - 1] : 1; }

// dst = src, or dst += alpha * src if accumulate; dst any strides (a view, written in place), src
// any strides broadcast to dst's shape. dst must not overlap src.
void assign(Tensor& dst, const Tensor& src, bool accumulate = false, float alpha = 1.0f);

// Copies `src` (any strides) into `dst`, a contiguous buffer of src.numel() floats.
void copy_into(float* dst, const Tensor& src);

}  // namespace m23::iter
