// GCC 12's AVX-512 intrinsics pass _mm512_undefined_ps() and, inlined into Eigen's 4x4 kernels
// with -march=native, trip -Wmaybe-uninitialized (GCC PR 105593): silenced for this file only, as
// in tensor/kernels/gemm_reference.cpp.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "geometry/triangulation.h"

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <array>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <string>

#include "geometry/local_motion.h"
#include "geometry/projection.h"
#include "tensor/error.h"
#include "tensor/shape_str.h"

namespace m23::geometry {
namespace {

// What the per-point solvers need from a camera.
struct CamRows {
  Eigen::Matrix<double, 3, 4> p;  // [R_w2c | t], t = -R_w2c position
  double f, cx, cy;
};

std::vector<CamRows> camera_rows(const std::vector<Camera>& cameras) {
  std::vector<CamRows> out;
  for (const Camera& c : cameras) {
    CamRows r;
    const Eigen::Matrix3d rw = c.rotation_w2c();
    r.p.leftCols<3>() = rw;
    r.p.col(3) = -(rw * c.position());
    r.f = c.intrinsics().focal;
    r.cx = c.intrinsics().cx;
    r.cy = c.intrinsics().cy;
    out.push_back(r);
  }
  return out;
}

// Failure codes recorded inside the parallel loops (exceptions cannot leave an OpenMP region).
enum Fail : int { kOk = 0, kFewViews = 1, kSingular = 2, kInfinity = 3 };

// Cholesky factor L of a symmetric 4x4 matrix plus delta I (lower triangle, unrolled loops).
struct Chol4 {
  double l[4][4] = {};
  bool factor(const Eigen::Matrix4d& a, double delta) {
    for (int j = 0; j < 4; ++j) {
      double d = a(j, j) + delta;
      for (int k = 0; k < j; ++k) d -= l[j][k] * l[j][k];
      if (!(d > 0)) return false;
      l[j][j] = std::sqrt(d);
      for (int i = j + 1; i < 4; ++i) {
        double v = a(i, j);
        for (int k = 0; k < j; ++k) v -= l[i][k] * l[j][k];
        l[i][j] = v / l[j][j];
      }
    }
    return true;
  }
  Eigen::Vector4d solve(const Eigen::Vector4d& b) const {  // (L L^T)^-1 b
    double y[4], x[4];
    for (int i = 0; i < 4; ++i) {
      double v = b[i];
      for (int k = 0; k < i; ++k) v -= l[i][k] * y[k];
      y[i] = v / l[i][i];
    }
    for (int i = 3; i >= 0; --i) {
      double v = y[i];
      for (int k = i + 1; k < 4; ++k) v -= l[k][i] * x[k];
      x[i] = v / l[i][i];
    }
    return {x[0], x[1], x[2], x[3]};
  }
};

}  // namespace

Tensor triangulate(const Tensor& kp, const std::vector<Camera>& cameras, Projection projection,
                   const Tensor& weights) {
  M23_CHECK(kp.defined() && kp.ndim() >= 2 && kp.size(-1) == 2,
            "triangulate: keypoints must be (V, ..., 2), got {}", shape_str(kp));
  const int64_t v = kp.size(0);
  M23_CHECK(v == static_cast<int64_t>(cameras.size()),
            "triangulate: keypoints {} have {} views but there are {} cameras", kp.shape().str(), v,
            cameras.size());
  M23_CHECK(v >= 2, "triangulate: {} view(s): at least 2 are needed to triangulate", v);
  const int64_t n = kp.numel() / (2 * v);
  Shape wshape = kp.shape();
  wshape.erase(wshape.ndim() - 1);
  const bool weighted = weights.defined();
  M23_CHECK(!weighted || weights.shape() == wshape,
            "triangulate: weights must be {} (keypoints without the last dim), got {}", wshape.str(),
            shape_str(weights));
  const Tensor kc = kp.contiguous();
  const Tensor wc = weighted ? weights.contiguous() : Tensor();
  const float* x = kc.data();
  const float* w = weighted ? wc.data() : nullptr;
  for (int64_t c = 0; c < v; ++c)
    for (int64_t i = 0; i < n; ++i) {
      const int64_t e = c * n + i;
      if (w)
        M23_CHECK(std::isfinite(w[e]) && w[e] >= 0,
                  "triangulate: weight {} of view {} point {} must be finite and >= 0", w[e], c, i);
      if (w && w[e] == 0) continue;  // a dropped view may hold NaN
      M23_CHECK(std::isfinite(x[e * 2]) && std::isfinite(x[e * 2 + 1]),
                "triangulate: view {} point {} is not finite ({}, {})", c, i, x[e * 2], x[e * 2 + 1]);
    }
  const std::vector<CamRows> cam = camera_rows(cameras);

  Shape oshape = kp.shape();
  oshape.erase(0);
  oshape[oshape.ndim() - 1] = 3;
  Tensor out = Tensor::empty(oshape);
  float* o = out.data();
  std::atomic<int64_t> bad_point{-1};
  std::atomic<int> bad_code{kOk};
  auto fail = [&](int64_t i, int code) {
  // Keep the smallest failing index, so that the message does not depend on the threads.
#pragma omp critical(m23_triangulate_fail)
    {
      const int64_t cur = bad_point.load();
      if (cur < 0 || i < cur) bad_point.store(i), bad_code.store(code);
    }
  };
  // View c's sight of point i: its squared weight (0 = not seen) and its image point in the
  // camera's normalised coordinates ((pixel - c) / f); both solvers below build on it.
  struct Sight {
    double ww, u, v;
    const CamRows* k;
  };
  auto sight = [&](int64_t c, int64_t i) {
    const int64_t e = c * n + i;
    const CamRows& k = cam[static_cast<size_t>(c)];
    const double ww = w ? double(w[e]) * double(w[e]) : 1.0;
    return Sight{ww, (double(x[e * 2]) - k.cx) / k.f, (double(x[e * 2 + 1]) - k.cy) / k.f, &k};
  };

  if (projection == Projection::Orthographic) {
    // Camera-level check: the stacked x, y rows of the rotations must span 3D.
    Eigen::Matrix3d m0 = Eigen::Matrix3d::Zero();
    for (const CamRows& c : cam) {
      const Eigen::Matrix<double, 2, 3> r = c.p.topLeftCorner<2, 3>();
      m0 += r.transpose() * r;
    }
    const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(m0).eigenvalues();
    M23_CHECK(
        ev[0] > 1e-9 * ev[2],
        "triangulate: the {} orthographic cameras look along parallel directions (e.g. coincident cameras): "
        "depth is undetermined (normal-matrix eigenvalues {:.3g}, {:.3g}, {:.3g})",
        v, ev[0], ev[1], ev[2]);
    const Eigen::Matrix3d m0_inv = m0.inverse();
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; ++i) {
      Eigen::Matrix3d m = weighted ? Eigen::Matrix3d::Zero() : m0;
      Eigen::Vector3d b = Eigen::Vector3d::Zero();
      int used = 0;
      for (int64_t c = 0; c < v; ++c) {
        const Sight s = sight(c, i);
        if (s.ww == 0) continue;
        ++used;
        const auto& p = s.k->p;
        const Eigen::Vector3d r0 = p.row(0).head<3>().transpose(), r1 = p.row(1).head<3>().transpose();
        b += s.ww * ((s.u - p(0, 3)) * r0 + (s.v - p(1, 3)) * r1);
        if (weighted) m += s.ww * (r0 * r0.transpose() + r1 * r1.transpose());
      }
      Eigen::Vector3d X;
      if (!weighted) {
        X = m0_inv * b;
      } else {
        if (used < 2) {
          fail(i, kFewViews);
          continue;
        }
        const double tr = m.trace();
        if (!(m.determinant() > 1e-10 * tr * tr * tr / 27.0)) {
          fail(i, kSingular);
          continue;
        }
        X = m.inverse() * b;
      }
      for (int k = 0; k < 3; ++k) o[i * 3 + k] = static_cast<float>(X[k]);
    }
  } else {
    // Camera-level check: at least two distinct camera centres.
    double spread = 0, scale = 0;
    for (const Camera& c : cameras) {
      spread = std::max(spread, (c.position() - cameras[0].position()).norm());
      scale = std::max(scale, c.distance());
    }
    M23_CHECK(spread > 1e-9 * scale,
              "triangulate: the {} perspective cameras share one centre ({}, {}, {}): depth is undetermined",
              v, cameras[0].position().x(), cameras[0].position().y(), cameras[0].position().z());
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; ++i) {
      Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
      int used = 0;
      for (int64_t c = 0; c < v; ++c) {
        const Sight s = sight(c, i);
        if (s.ww == 0) continue;
        ++used;
        const auto& p = s.k->p;
        const Eigen::Matrix<double, 1, 4> a0 = s.u * p.row(2) - p.row(0), a1 = s.v * p.row(2) - p.row(1);
        m.noalias() += s.ww * (a0.transpose() * a0 + a1.transpose() * a1);
      }
      if (used < 2) {
        fail(i, kFewViews);
        continue;
      }
      // Smallest eigenvector of m by inverse iteration (a hand-unrolled 4x4 Cholesky of
      // m + delta I, in place of Eigen's pivoting LDLT); the eigensolver when the
      // factorisation or the convergence check fails.
      const double tr = m.trace();
      Eigen::Vector4d h(0, 0, 0, 1);
      Chol4 chol;
      bool ok = chol.factor(m, 1e-14 * tr), converged = false;
      // Stop as soon as h is an eigenvector to 1e-10 of the trace (one step for exact rays, about
      // three for noisy ones: the error shrinks by lambda_0 / lambda_1 per step).
      for (int it = 0; ok && !converged && it < 6; ++it) {
        h = chol.solve(h);
        const double nh = h.norm();
        ok = std::isfinite(nh) && nh > 0;
        if (!ok) break;
        h /= nh;
        const Eigen::Vector4d mh = m * h;
        converged = (mh - h.dot(mh) * h).norm() <= 1e-10 * tr;
      }
      ok = ok && converged;
      if (!ok) h = Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d>(m).eigenvectors().col(0);
      if (!(std::abs(h[3]) > 1e-12 * h.head<3>().norm())) {
        fail(i, kInfinity);
        continue;
      }
      for (int k = 0; k < 3; ++k) o[i * 3 + k] = static_cast<float>(h[k] / h[3]);
    }
  }
  const int64_t bi = bad_point.load();
  if (bi >= 0) {
    const int code = bad_code.load();
    throw Error(fmt::format("triangulate ({}): point {}: {}", projection_name(projection), bi,
                            code == kFewViews ? "fewer than 2 views with weight > 0"
                            : code == kSingular
                                ? "the views with weight > 0 cannot determine it (parallel rays)"
                                : "the solution is at infinity (parallel rays)"));
  }
  return out;
}

Tensor triangulate_reproject(const Tensor& kp, const std::vector<Camera>& cameras, Projection projection,
                             const Tensor& weights) {
  return project_points(triangulate(kp, cameras, projection, weights), cameras, projection);
}

Tensor local_to_global(const Tensor& local, const Eigen::Vector3d& origin) {
  M23_CHECK(local.defined() && local.ndim() == 3 && local.size(1) == kJoints + 1 && local.size(2) == 3,
            "local_to_global: local motion must be (F, 23, 3), got {}", shape_str(local));
  const int64_t f = local.size(0);
  const Tensor c = local.contiguous();
  const float* p = c.data();
  Tensor out = Tensor::empty({f, kJoints, 3});
  float* o = out.data();
  Eigen::Vector3d acc = origin;  // origin + sum of next-root offsets of frames < t
  for (int64_t t = 0; t < f; ++t) {
    const float* q = p + t * (kJoints + 1) * 3;
    for (int j = 0; j < kJoints; ++j)
      for (int k = 0; k < 3; ++k)
        o[(t * kJoints + j) * 3 + k] = static_cast<float>(double(q[j * 3 + k]) + acc[k]);
    for (int k = 0; k < 3; ++k) acc[k] += double(q[kJoints * 3 + k]);
  }
  return out;
}

HeightNorm height_norm(std::string_view name) {
  if (name == "none") return HeightNorm::None;
  if (name == "frame") return HeightNorm::Frame;
  if (name == "clip") return HeightNorm::Clip;
  throw Error(fmt::format("unknown height normalisation '{}' (known: frame, clip, none)", name));
}

const char* height_norm_name(HeightNorm h) {
  switch (h) {
    case HeightNorm::None:
      return "none";
    case HeightNorm::Frame:
      return "frame";
    case HeightNorm::Clip:
      return "clip";
  }
  return "?";
}

FloorMode floor_mode(std::string_view name) {
  if (name == "none") return FloorMode::None;
  if (name == "envelope") return FloorMode::Envelope;
  throw Error(fmt::format("unknown floor rule '{}' (known: none, envelope)", name));
}

const char* floor_mode_name(FloorMode f) { return f == FloorMode::None ? "none" : "envelope"; }

Chirality chirality(std::string_view name) {
  if (name == "feet") return Chirality::Feet;
  if (name == "none") return Chirality::None;
  throw Error(fmt::format("unknown chirality rule '{}' (known: feet, none)", name));
}

const char* chirality_name(Chirality c) { return c == Chirality::Feet ? "feet" : "none"; }

MirroredFrames mirrored_frames(const Tensor& joints) {
  M23_CHECK(joints.defined() && joints.ndim() == 3 && joints.size(1) == 22 && joints.size(2) == 3,
            "mirrored_frames: joints must be (F, 22, 3), got {}", shape_str(joints));
  const Tensor c = joints.contiguous();
  const float* p = c.data();
  auto at = [&](int64_t t, int j, int a) { return double(p[(t * 22 + j) * 3 + a]); };
  MirroredFrames r;
  for (int64_t t = 0; t < joints.size(0); ++t) {
    const double ax = at(t, 2, 0) - at(t, 1, 0) + at(t, 17, 0) - at(t, 16, 0);
    const double az = at(t, 2, 2) - at(t, 1, 2) + at(t, 17, 2) - at(t, 16, 2);
    const double fx = az, fz = -ax, fn = std::hypot(fx, fz);  // cross((0, 1, 0), across)
    const double tx = at(t, 10, 0) - at(t, 7, 0) + at(t, 11, 0) - at(t, 8, 0);
    const double tz = at(t, 10, 2) - at(t, 7, 2) + at(t, 11, 2) - at(t, 8, 2);
    const double tn = std::hypot(tx, tz);
    if (!(fn >= 1e-3 && tn >= 1e-3)) continue;  // also skips NaN
    ++r.oriented;
    r.mirrored += (fx * tx + fz * tz) / (fn * tn) < -0.5 ? 1 : 0;
  }
  return r;
}

double mirrored_share(const Tensor& joints) { return mirrored_frames(joints).share(); }

Tensor fix_chirality(const Tensor& joints, bool* swapped) {
  const bool mirror = mirrored_share(joints) > 0.5;
  if (swapped) *swapped = mirror;
  if (!mirror) return joints;
  Tensor out = joints.contiguous().clone();
  float* o = out.data();
  for (int64_t i = 0; i < out.numel(); i += 3) o[i] = -o[i];
  return out;
}

HeightNormalized height_normalize(const Tensor& points, HeightNorm mode) {
  M23_CHECK(points.defined() && points.ndim() == 3 && points.size(1) >= 16 && points.size(2) == 3,
            "height_normalize: points must be (F, P >= 16, 3), got {}", shape_str(points));
  const int64_t f = points.size(0), np = points.size(1);
  const Tensor c = points.contiguous();
  const float* p = c.data();
  HeightNormalized out{Tensor::empty(points.shape()), Tensor::empty({f})};
  float* o = out.points.data();
  float* s = out.scale.data();
  static constexpr int kLeft[] = {0, 1, 4, 7, 10}, kRight[] = {0, 2, 5, 8, 11},
                       kSpine[] = {0, 3, 6, 9, 12, 15};
  std::vector<double> scales(static_cast<size_t>(f), 1.0);
  if (mode != HeightNorm::None)
    for (int64_t t = 0; t < f; ++t) {
      const float* q = p + t * np * 3;
      auto bone = [&](int a, int b) {
        const Eigen::Vector3d d(double(q[a * 3]) - q[b * 3], double(q[a * 3 + 1]) - q[b * 3 + 1],
                                double(q[a * 3 + 2]) - q[b * 3 + 2]);
        return d.norm();
      };
      double left = 0, right = 0, spine = 0;
      for (int k = 0; k < 4; ++k)
        left += bone(kLeft[k], kLeft[k + 1]), right += bone(kRight[k], kRight[k + 1]);
      for (int k = 0; k < 5; ++k) spine += bone(kSpine[k], kSpine[k + 1]);
      const double height = (left + right) / 2.0 + spine;
      scales[static_cast<size_t>(t)] = std::clamp(kNeutralHeight / (height + 1e-9), 0.0, kMaxHeightScale);
    }
  if (mode == HeightNorm::Clip && f > 0) {
    std::vector<double> sorted = scales;
    std::sort(sorted.begin(), sorted.end());
    const size_t n = sorted.size();
    const double median = n % 2 ? sorted[n / 2] : (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0;
    std::fill(scales.begin(), scales.end(), median);
  }
  for (int64_t t = 0; t < f; ++t) {
    const double scale = scales[static_cast<size_t>(t)];
    s[t] = static_cast<float>(scale);
    for (int64_t i = 0; i < np * 3; ++i)
      o[t * np * 3 + i] = static_cast<float>(double(p[t * np * 3 + i]) * scale);
  }
  return out;
}

Tensor floor_envelope(const Tensor& joints, int window) {
  M23_CHECK(joints.defined() && joints.ndim() == 3 && joints.size(1) >= 1 && joints.size(2) == 3,
            "floor_envelope: joints must be (F, J, 3), got {}", shape_str(joints));
  M23_CHECK(window >= 1, "floor_envelope: the window must be >= 1 frame, got {}", window);
  const int64_t f = joints.size(0), nj = joints.size(1);
  const Tensor c = joints.contiguous();
  const float* p = c.data();
  std::vector<double> m(static_cast<size_t>(f));
  for (int64_t t = 0; t < f; ++t) {
    double lo = std::numeric_limits<double>::infinity();
    for (int64_t j = 0; j < nj; ++j) lo = std::min(lo, double(p[(t * nj + j) * 3 + 1]));
    M23_CHECK(std::isfinite(lo), "floor_envelope: frame {} is not finite", t);
    m[static_cast<size_t>(t)] = lo;
  }
  // The least-squares line through m(t).
  double st = 0, sm = 0, stt = 0, stm = 0;
  for (int64_t t = 0; t < f; ++t) {
    const double td = static_cast<double>(t), v = m[static_cast<size_t>(t)];
    st += td, sm += v, stt += td * td, stm += td * v;
  }
  const double n = static_cast<double>(f), den = n * stt - st * st;
  const double slope = f > 1 && den != 0 ? (n * stm - st * sm) / den : 0.0;
  const double icpt = f > 0 ? (sm - slope * st) / n : 0.0;
  auto line = [&](int64_t t) { return icpt + slope * static_cast<double>(t); };
  // The opening of the residual: running minimum, then running maximum (half-width window / 2).
  const int64_t h = window / 2;
  std::vector<double> r(static_cast<size_t>(f)), e(static_cast<size_t>(f)), o(static_cast<size_t>(f));
  for (int64_t t = 0; t < f; ++t) r[static_cast<size_t>(t)] = m[static_cast<size_t>(t)] - line(t);
  for (int64_t t = 0; t < f; ++t) {
    double lo = std::numeric_limits<double>::infinity();
    for (int64_t u = std::max<int64_t>(0, t - h); u <= std::min(f - 1, t + h); ++u)
      lo = std::min(lo, r[static_cast<size_t>(u)]);
    e[static_cast<size_t>(t)] = lo;
  }
  for (int64_t t = 0; t < f; ++t) {
    double hi = -std::numeric_limits<double>::infinity();
    for (int64_t u = std::max<int64_t>(0, t - h); u <= std::min(f - 1, t + h); ++u)
      hi = std::max(hi, e[static_cast<size_t>(u)]);
    o[static_cast<size_t>(t)] = hi;
  }
  // Within h of an end the windows are cut off, which flattens a curved drift there: those frames
  // take the least-squares parabola through the opening's next `window` frames inwards, or m - L
  // itself where that is lower (an opening never exceeds it), when the clip has the frames.
  if (f >= 2 * h + window && h > 0) {
    auto quadratic = [&](int64_t first) {  // c0 + c1 s + c2 s^2, s = t - first, over the window
      Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
      Eigen::Vector3d b = Eigen::Vector3d::Zero();
      for (int64_t t = first; t < first + window; ++t) {
        const double sd = static_cast<double>(t - first);
        const Eigen::Vector3d phi(1.0, sd, sd * sd);
        a += phi * phi.transpose();
        b += phi * o[static_cast<size_t>(t)];
      }
      const Eigen::Vector3d coef = a.ldlt().solve(b);
      return [coef, first](int64_t t) {
        const double sd = static_cast<double>(t - first);
        return coef[0] + coef[1] * sd + coef[2] * sd * sd;
      };
    };
    const auto q0 = quadratic(h), q1 = quadratic(f - h - window);
    for (int64_t t = 0; t < h; ++t) {
      o[static_cast<size_t>(t)] = std::min(r[static_cast<size_t>(t)], q0(t));
      const int64_t u = f - 1 - t;
      o[static_cast<size_t>(u)] = std::min(r[static_cast<size_t>(u)], q1(u));
    }
    // A clip that starts (ends) off that floor for `window` frames or more is not a jump but a
    // drift (a body does not fly that long): the frames before the first (after the last) contact
    // are put on the floor.
    constexpr double kContact = 0.02;  // m above the floor that count as touching it
    int64_t k0 = 0, k1 = f - 1;
    while (k0 < f && r[static_cast<size_t>(k0)] > q0(k0) + kContact) ++k0;
    while (k1 >= 0 && r[static_cast<size_t>(k1)] > q1(k1) + kContact) --k1;
    if (k0 >= window && k0 < f)
      for (int64_t t = 0; t < k0; ++t) o[static_cast<size_t>(t)] = r[static_cast<size_t>(t)];
    if (f - 1 - k1 >= window && k1 >= 0)
      for (int64_t t = k1 + 1; t < f; ++t) o[static_cast<size_t>(t)] = r[static_cast<size_t>(t)];
  }
  // A centred moving average over window / 4 each side, shrunk symmetrically at the ends.
  const int64_t hs = window / 4;
  Tensor out = Tensor::empty({f});
  for (int64_t t = 0; t < f; ++t) {
    const int64_t w = std::min({hs, t, f - 1 - t});
    double acc = 0;
    for (int64_t u = t - w; u <= t + w; ++u) acc += o[static_cast<size_t>(u)];
    out.data()[t] = static_cast<float>(line(t) + acc / static_cast<double>(2 * w + 1));
  }
  return out;
}

Tensor put_on_floor_envelope(const Tensor& joints, int window) {
  const Tensor fl = floor_envelope(joints, window);
  Tensor out = joints.contiguous().clone();
  const int64_t f = joints.size(0), nj = joints.size(1);
  float* o = out.data();
  for (int64_t t = 0; t < f; ++t)
    for (int64_t j = 0; j < nj; ++j) o[(t * nj + j) * 3 + 1] -= fl.data()[t];
  return out;
}

namespace {

// x (V, F, 22, 2) normalised local motion -> (V, F, 23, 2) pixels with the root prepended at the
// principal point. box_size <= 0: S = 2 f (orthographic only).
Tensor local_to_pixels(const Tensor& x, const std::vector<Camera>& cameras, Projection projection,
                       double box_size, const char* op) {
  M23_CHECK(x.defined() && x.ndim() == 4 && x.size(2) == kLocalPoints && x.size(3) == 2,
            "{}: local motion must be (V, F, 22, 2), got {}", op, shape_str(x));
  const int64_t v = x.size(0), f = x.size(1);
  M23_CHECK(v == static_cast<int64_t>(cameras.size()),
            "{}: local motion has {} views but there are {} cameras", op, v, cameras.size());
  M23_CHECK(box_size > 0 || projection == Projection::Orthographic,
            "{}: perspective cameras need the normalisation box size (got {})", op, box_size);
  M23_CHECK(std::isfinite(box_size), "{}: box size {} is not finite", op, box_size);
  const Tensor c = x.contiguous();
  const float* p = c.data();
  Tensor out = Tensor::empty({v, f, kLocalPoints + 1, 2});
  float* o = out.data();
  for (int64_t vv = 0; vv < v; ++vv) {
    const Intrinsics& k = cameras[static_cast<size_t>(vv)].intrinsics();
    const double h = box_size > 0 ? box_size / 2.0 : k.focal;
    for (int64_t t = 0; t < f; ++t) {
      float* ot = o + (vv * f + t) * (kLocalPoints + 1) * 2;
      const float* pt = p + (vv * f + t) * kLocalPoints * 2;
      ot[0] = static_cast<float>(k.cx);
      ot[1] = static_cast<float>(k.cy);
      for (int j = 0; j < kLocalPoints; ++j) {
        ot[(j + 1) * 2] = static_cast<float>(double(pt[j * 2]) * h + k.cx);
        ot[(j + 1) * 2 + 1] = static_cast<float>(double(pt[j * 2 + 1]) * h + k.cy);
      }
    }
  }
  return out;
}

// weights (V, F, 22) -> (V, F, 23) with weight 1 for the root.
Tensor root_weights(const Tensor& w, const Tensor& x, const char* op) {
  if (!w.defined()) return Tensor();
  M23_CHECK(w.ndim() == 3 && w.size(0) == x.size(0) && w.size(1) == x.size(1) && w.size(2) == kLocalPoints,
            "{}: weights must be (V, F, 22) for local motion {}, got {}", op, x.shape().str(),
            w.shape().str());
  const Tensor c = w.contiguous();
  const int64_t vf = w.size(0) * w.size(1);
  Tensor out = Tensor::empty({w.size(0), w.size(1), kLocalPoints + 1});
  for (int64_t i = 0; i < vf; ++i) {
    out.data()[i * (kLocalPoints + 1)] = 1.0f;
    std::copy_n(c.data() + i * kLocalPoints, kLocalPoints, out.data() + i * (kLocalPoints + 1) + 1);
  }
  return out;
}

}  // namespace

Tensor recover_joints(const Tensor& x, const std::vector<Camera>& cameras, Projection projection,
                      const RecoverOptions& opt) {
  const Tensor pix = local_to_pixels(x, cameras, projection, opt.box_size, "recover_joints");
  Tensor local =
      triangulate(pix, root_following(cameras), projection, root_weights(opt.weights, x, "recover_joints"));
  if (opt.height_norm != HeightNorm::None) local = height_normalize(local, opt.height_norm).points;
  const Tensor joints = local_to_global(local, opt.origin);
  return opt.floor == FloorMode::Envelope ? put_on_floor_envelope(joints, opt.floor_window) : joints;
}

Tensor consistent_local_motion(const Tensor& x, const std::vector<Camera>& cameras, Projection projection,
                               double box_size, const Tensor& weights) {
  const Tensor pix = local_to_pixels(x, cameras, projection, box_size, "consistent_local_motion");
  const std::vector<Camera> cams = root_following(cameras);
  const Tensor re =
      triangulate_reproject(pix, cams, projection, root_weights(weights, x, "consistent_local_motion"));
  const int64_t v = x.size(0), f = x.size(1);
  Tensor out = Tensor::empty(x.shape());
  float* o = out.data();
  const float* r = re.data();
  for (int64_t vv = 0; vv < v; ++vv) {
    const Intrinsics& k = cams[static_cast<size_t>(vv)].intrinsics();
    const double inv = box_size > 0 ? 2.0 / box_size : 1.0 / k.focal;
    for (int64_t t = 0; t < f; ++t)
      for (int j = 0; j < kLocalPoints; ++j) {
        const float* q = r + ((vv * f + t) * (kLocalPoints + 1) + j + 1) * 2;
        float* d = o + ((vv * f + t) * kLocalPoints + j) * 2;
        d[0] = static_cast<float>((double(q[0]) - k.cx) * inv);
        d[1] = static_cast<float>((double(q[1]) - k.cy) * inv);
      }
  }
  return out;
}

double view_disagreement(const Tensor& x, const std::vector<Camera>& cameras, Projection projection,
                         double box_size) {
  const Tensor re = consistent_local_motion(x, cameras, projection, box_size);
  const Tensor c = x.contiguous();
  const float *p = c.data(), *q = re.data();
  double num = 0, den = 0;
  for (int64_t i = 0; i < c.numel(); ++i) {
    const double d = double(q[i]) - double(p[i]);
    num += d * d;
    den += double(p[i]) * double(p[i]);
  }
  return den > 0 ? std::sqrt(num / den) : 0.0;
}

}  // namespace m23::geometry
