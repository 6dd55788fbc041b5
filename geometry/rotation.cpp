#include "geometry/rotation.h"

#include <Eigen/Geometry>

#include <cmath>
#include <string>
#include <vector>

#include "tensor/error.h"

namespace m23::geometry {

Quat qmul(const Quat& q, const Quat& r) {
  const double w0 = q[0], x0 = q[1], y0 = q[2], z0 = q[3];
  const double w1 = r[0], x1 = r[1], y1 = r[2], z1 = r[3];
  return Quat(w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,  //
              w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,  //
              w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,  //
              w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1);
}

Quat qinv(const Quat& q) { return Quat(q[0], -q[1], -q[2], -q[3]); }

Quat qnormalize(const Quat& q) { return q / q.norm(); }

Vec3 qrot(const Quat& q, const Vec3& v) {
  const Vec3 u(q[1], q[2], q[3]);
  const Vec3 uv = u.cross(v);
  const Vec3 uuv = u.cross(uv);
  return v + 2.0 * (q[0] * uv + uuv);
}

Quat qbetween(const Vec3& v0, const Vec3& v1) {
  const Vec3 c = v0.cross(v1);
  const double n = std::sqrt(v0.squaredNorm() * v1.squaredNorm());
  const double w = n + v0.dot(v1);
  Quat q(w, c[0], c[1], c[2]);
  const double qn = q.norm();
  // Opposite (or zero) vectors: q is (numerically) zero. Relative test, so that tiny vectors work.
  if (!(qn > 1e-12 * n)) {
    if (n == 0.0) return quat_identity();
    // Half turn about any axis perpendicular to v0.
    Vec3 axis = v0.cross(Vec3::UnitX());
    if (axis.squaredNorm() < 1e-12 * v0.squaredNorm()) axis = v0.cross(Vec3::UnitY());
    axis.normalize();
    return Quat(0.0, axis[0], axis[1], axis[2]);
  }
  return q / qn;
}

Quat quat_about_y(double angle) { return Quat(std::cos(angle / 2), 0.0, std::sin(angle / 2), 0.0); }

Mat3 quat_to_matrix(const Quat& q) {
  const double r = q[0], i = q[1], j = q[2], k = q[3];
  const double s = 2.0 / q.squaredNorm();
  Mat3 m;
  m << 1 - s * (j * j + k * k), s * (i * j - k * r), s * (i * k + j * r),  //
      s * (i * j + k * r), 1 - s * (i * i + k * k), s * (j * k - i * r),   //
      s * (i * k - j * r), s * (j * k + i * r), 1 - s * (i * i + j * j);
  return m;
}

Quat matrix_to_quat(const Mat3& m) {
  // Shepperd: pick the largest of 4w², 4x², 4y², 4z² to divide by.
  const double tr = m.trace();
  Quat q;
  if (tr >= m(0, 0) && tr >= m(1, 1) && tr >= m(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + tr);
    q = Quat(0.25 * s, (m(2, 1) - m(1, 2)) / s, (m(0, 2) - m(2, 0)) / s, (m(1, 0) - m(0, 1)) / s);
  } else if (m(0, 0) >= m(1, 1) && m(0, 0) >= m(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + m(0, 0) - m(1, 1) - m(2, 2));
    q = Quat((m(2, 1) - m(1, 2)) / s, 0.25 * s, (m(0, 1) + m(1, 0)) / s, (m(0, 2) + m(2, 0)) / s);
  } else if (m(1, 1) >= m(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + m(1, 1) - m(0, 0) - m(2, 2));
    q = Quat((m(0, 2) - m(2, 0)) / s, (m(0, 1) + m(1, 0)) / s, 0.25 * s, (m(1, 2) + m(2, 1)) / s);
  } else {
    const double s = 2.0 * std::sqrt(1.0 + m(2, 2) - m(0, 0) - m(1, 1));
    q = Quat((m(1, 0) - m(0, 1)) / s, (m(0, 2) + m(2, 0)) / s, (m(1, 2) + m(2, 1)) / s, 0.25 * s);
  }
  if (q[0] < 0) q = -q;
  return qnormalize(q);
}

Vec6 matrix_to_cont6d(const Mat3& m) {
  Vec6 c;
  c << m(0, 0), m(1, 0), m(2, 0), m(0, 1), m(1, 1), m(2, 1);
  return c;
}

Mat3 cont6d_to_matrix(const Vec6& c) {
  const Vec3 x = Vec3(c[0], c[1], c[2]).normalized();
  const Vec3 z = x.cross(Vec3(c[3], c[4], c[5])).normalized();
  const Vec3 y = z.cross(x);
  Mat3 m;
  m.col(0) = x;
  m.col(1) = y;
  m.col(2) = z;
  return m;
}

Vec6 quat_to_cont6d(const Quat& q) { return matrix_to_cont6d(quat_to_matrix(q)); }

Quat cont6d_to_quat(const Vec6& c) { return matrix_to_quat(cont6d_to_matrix(c)); }

Quat axis_angle_to_quat(const Vec3& aa) {
  const double theta = aa.norm();
  // sin(θ/2)/θ, by its Taylor series below 1e-4 (error < 1e-17).
  const double k = theta < 1e-4 ? 0.5 - theta * theta / 48.0 : std::sin(0.5 * theta) / theta;
  return Quat(std::cos(0.5 * theta), k * aa[0], k * aa[1], k * aa[2]);
}

Vec3 quat_to_axis_angle(const Quat& qin) {
  Quat q = qnormalize(qin);
  if (q[0] < 0) q = -q;  // angle in [0, π]
  const Vec3 u(q[1], q[2], q[3]);
  const double s = u.norm();
  const double theta = 2.0 * std::atan2(s, q[0]);
  // θ / sin(θ/2); → 2 as s → 0.
  const double k = s < 1e-8 ? 2.0 / q[0] : theta / s;
  return k * u;
}

Mat3 axis_angle_to_matrix(const Vec3& aa) { return quat_to_matrix(axis_angle_to_quat(aa)); }

Vec3 matrix_to_axis_angle(const Mat3& m) { return quat_to_axis_angle(matrix_to_quat(m)); }

// ---------------------------------------------------------------------------------------------
// Batched versions: read rows of the last dim(s) as doubles, apply, write float32.

namespace {

// Checks the trailing dims of `t` against `tail` and returns the number of leading elements.
int64_t leading(const Tensor& t, std::initializer_list<int64_t> tail, const char* op, const char* arg) {
  M23_CHECK(t.defined(), "{}: {} is undefined", op, arg);
  const int nt = static_cast<int>(tail.size());
  bool ok = t.ndim() >= nt;
  int d = t.ndim() - nt;
  for (int64_t e : tail) ok = ok && t.size(d++) == e;
  if (!ok) {
    std::string want = "(...";
    for (int64_t e : tail) want += fmt::format(", {}", e);
    throw Error(fmt::format("{}: {} must have shape {}), got {}", op, arg, want, t.shape()));
  }
  int64_t n = 1;
  for (int i = 0; i < t.ndim() - nt; ++i) n *= t.size(i);
  return n;
}

Shape with_tail(const Tensor& t, int drop, std::initializer_list<int64_t> tail) {
  Shape s;
  for (int i = 0; i < t.ndim() - drop; ++i) s.push_back(t.size(i));
  for (int64_t e : tail) s.push_back(e);
  return s;
}

template <int N>
Eigen::Matrix<double, N, 1> load(const float* p) {
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v[i] = p[i];
  return v;
}

template <class V>
void store(const V& v, float* p) {
  for (int i = 0; i < static_cast<int>(v.size()); ++i) p[i] = static_cast<float>(v.data()[i]);
}

Mat3 load_mat(const float* p) {
  Mat3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = p[r * 3 + c];
  return m;
}

void store_mat(const Mat3& m, float* p) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p[r * 3 + c] = static_cast<float>(m(r, c));
}

// out = f(in) row by row: `in` has trailing size NI per element, out NO.
template <int NI, int NO, class F>
Tensor map1(const Tensor& in, int64_t n, const Shape& out_shape, F&& f) {
  const Tensor a = in.detach().contiguous();
  Tensor out = Tensor::empty(out_shape);
  const float* pa = a.data();
  float* po = out.data();
  for (int64_t i = 0; i < n; ++i) f(pa + i * NI, po + i * NO);
  return out;
}

template <int NA, int NB, int NO, class F>
Tensor map2(const Tensor& x, const Tensor& y, int64_t n, const Shape& out_shape, F&& f) {
  const Tensor a = x.detach().contiguous(), b = y.detach().contiguous();
  Tensor out = Tensor::empty(out_shape);
  const float *pa = a.data(), *pb = b.data();
  float* po = out.data();
  for (int64_t i = 0; i < n; ++i) f(pa + i * NA, pb + i * NB, po + i * NO);
  return out;
}

void same_leading(const Tensor& a, int da, const Tensor& b, int db, const char* op) {
  bool ok = a.ndim() - da == b.ndim() - db;
  for (int i = 0; ok && i < a.ndim() - da; ++i) ok = a.size(i) == b.size(i);
  M23_CHECK(ok, "{}: leading dims differ: {} and {}", op, a.shape(), b.shape());
}

}  // namespace

Tensor qmul(const Tensor& q, const Tensor& r) {
  const int64_t n = leading(q, {4}, "qmul", "q");
  leading(r, {4}, "qmul", "r");
  same_leading(q, 1, r, 1, "qmul");
  return map2<4, 4, 4>(q, r, n, q.shape(), [](const float* a, const float* b, float* o) {
    store(qmul(load<4>(a), load<4>(b)), o);
  });
}

Tensor qinv(const Tensor& q) {
  const int64_t n = leading(q, {4}, "qinv", "q");
  return map1<4, 4>(q, n, q.shape(), [](const float* a, float* o) { store(qinv(load<4>(a)), o); });
}

Tensor qrot(const Tensor& q, const Tensor& v) {
  const int64_t n = leading(q, {4}, "qrot", "q");
  leading(v, {3}, "qrot", "v");
  same_leading(q, 1, v, 1, "qrot");
  return map2<4, 3, 3>(q, v, n, v.shape(), [](const float* a, const float* b, float* o) {
    store(qrot(load<4>(a), load<3>(b)), o);
  });
}

Tensor qbetween(const Tensor& v0, const Tensor& v1) {
  const int64_t n = leading(v0, {3}, "qbetween", "v0");
  leading(v1, {3}, "qbetween", "v1");
  same_leading(v0, 1, v1, 1, "qbetween");
  return map2<3, 3, 4>(v0, v1, n, with_tail(v0, 1, {4}), [](const float* a, const float* b, float* o) {
    store(qbetween(load<3>(a), load<3>(b)), o);
  });
}

Tensor quat_to_matrix(const Tensor& q) {
  const int64_t n = leading(q, {4}, "quat_to_matrix", "q");
  return map1<4, 9>(q, n, with_tail(q, 1, {3, 3}),
                    [](const float* a, float* o) { store_mat(quat_to_matrix(load<4>(a)), o); });
}

Tensor matrix_to_quat(const Tensor& m) {
  const int64_t n = leading(m, {3, 3}, "matrix_to_quat", "m");
  return map1<9, 4>(m, n, with_tail(m, 2, {4}),
                    [](const float* a, float* o) { store(matrix_to_quat(load_mat(a)), o); });
}

Tensor quat_to_cont6d(const Tensor& q) {
  const int64_t n = leading(q, {4}, "quat_to_cont6d", "q");
  return map1<4, 6>(q, n, with_tail(q, 1, {6}),
                    [](const float* a, float* o) { store(quat_to_cont6d(load<4>(a)), o); });
}

Tensor cont6d_to_matrix(const Tensor& c) {
  const int64_t n = leading(c, {6}, "cont6d_to_matrix", "c");
  return map1<6, 9>(c, n, with_tail(c, 1, {3, 3}),
                    [](const float* a, float* o) { store_mat(cont6d_to_matrix(load<6>(a)), o); });
}

Tensor cont6d_to_quat(const Tensor& c) {
  const int64_t n = leading(c, {6}, "cont6d_to_quat", "c");
  return map1<6, 4>(c, n, with_tail(c, 1, {4}),
                    [](const float* a, float* o) { store(cont6d_to_quat(load<6>(a)), o); });
}

Tensor matrix_to_cont6d(const Tensor& m) {
  const int64_t n = leading(m, {3, 3}, "matrix_to_cont6d", "m");
  return map1<9, 6>(m, n, with_tail(m, 2, {6}),
                    [](const float* a, float* o) { store(matrix_to_cont6d(load_mat(a)), o); });
}

Tensor axis_angle_to_quat(const Tensor& aa) {
  const int64_t n = leading(aa, {3}, "axis_angle_to_quat", "aa");
  return map1<3, 4>(aa, n, with_tail(aa, 1, {4}),
                    [](const float* a, float* o) { store(axis_angle_to_quat(load<3>(a)), o); });
}

Tensor quat_to_axis_angle(const Tensor& q) {
  const int64_t n = leading(q, {4}, "quat_to_axis_angle", "q");
  return map1<4, 3>(q, n, with_tail(q, 1, {3}),
                    [](const float* a, float* o) { store(quat_to_axis_angle(load<4>(a)), o); });
}

Tensor qfix(const Tensor& q) {
  M23_CHECK(q.defined() && q.ndim() == 3 && q.size(2) == 4, "qfix: q must have shape (L, J, 4), got {}",
            q.defined() ? q.shape() : Shape{});
  Tensor out = q.detach().clone();
  const int64_t L = q.size(0), J = q.size(1);
  float* p = out.data();
  // Compare with the ORIGINAL previous frame (as HumanML3D: dot products of q, cumulative flips).
  const Tensor src = q.detach().contiguous();
  const float* s = src.data();
  for (int64_t j = 0; j < J; ++j) {
    bool flip = false;
    for (int64_t t = 1; t < L; ++t) {
      const float* a = s + (t * J + j) * 4;
      const float* b = s + ((t - 1) * J + j) * 4;
      double dot = 0;
      for (int k = 0; k < 4; ++k) dot += static_cast<double>(a[k]) * b[k];
      if (dot < 0) flip = !flip;
      if (flip)
        for (int k = 0; k < 4; ++k) p[(t * J + j) * 4 + k] = -a[k];
    }
  }
  return out;
}

}  // namespace m23::geometry
