#include "geometry/projection.h"

#include <cmath>
#include <string>

#include "tensor/error.h"
#include "tensor/shape_str.h"

namespace m23::geometry {
namespace {

// (..., 3) -> N, with a clear error otherwise.
int64_t num_points(const Tensor& t, const char* op) {
  M23_CHECK(t.defined() && t.ndim() >= 1 && t.size(-1) == 3, "{}: points must be (..., 3), got {}", op,
            shape_str(t));
  return t.numel() / 3;
}

Shape views_shape(const Shape& in, int64_t views, int64_t last) {
  Shape s = in;
  s[s.ndim() - 1] = last;
  s.insert(0, views);
  return s;
}

void check_finite(const float* p, int64_t n, const char* op) {
  for (int64_t i = 0; i < n; ++i)
    M23_CHECK(std::isfinite(p[i]), "{}: point {} coordinate {} is not finite ({})", op, i / 3, i % 3, p[i]);
}

}  // namespace

Tensor project_points(const Tensor& points, const std::vector<Camera>& cameras, Projection projection) {
  const int64_t n = num_points(points, "project_points");
  M23_CHECK(!cameras.empty(), "project_points: no cameras");
  const Tensor pts = points.contiguous();
  const float* p = pts.data();
  check_finite(p, n * 3, "project_points");
  const int64_t v = static_cast<int64_t>(cameras.size());
  Tensor out = Tensor::empty(views_shape(points.shape(), v, 2));
  float* o = out.data();
  for (int64_t c = 0; c < v; ++c) {
    const Camera& cam = cameras[static_cast<size_t>(c)];
    const Eigen::Matrix3d r = cam.rotation_w2c();
    const Eigen::Vector3d pos = cam.position();
    const double f = cam.intrinsics().focal, cx = cam.intrinsics().cx, cy = cam.intrinsics().cy;
    int64_t bad = -1;
#pragma omp parallel for schedule(static) if (n > 4096)
    for (int64_t i = 0; i < n; ++i) {
      const Eigen::Vector3d xc = r * (Eigen::Vector3d(p[i * 3], p[i * 3 + 1], p[i * 3 + 2]) - pos);
      double u = xc.x(), w = xc.y();
      if (projection == Projection::Perspective) {
        if (!(xc.z() > 1e-6)) {
#pragma omp critical
          bad = i;
          continue;
        }
        u /= xc.z();
        w /= xc.z();
      }
      o[(c * n + i) * 2] = static_cast<float>(f * u + cx);
      o[(c * n + i) * 2 + 1] = static_cast<float>(f * w + cy);
    }
    M23_CHECK(bad < 0,
              "project_points: point {} ({}, {}, {}) is behind perspective camera {} (azimuth {:.1f} deg)",
              bad, p[bad * 3], p[bad * 3 + 1], p[bad * 3 + 2], c, cam.azimuth() * 180.0 / 3.141592653589793);
  }
  return out;
}

Tensor to_camera_coords(const Tensor& points, const std::vector<Camera>& cameras) {
  const int64_t n = num_points(points, "to_camera_coords");
  M23_CHECK(!cameras.empty(), "to_camera_coords: no cameras");
  const Tensor pts = points.contiguous();
  const float* p = pts.data();
  const int64_t v = static_cast<int64_t>(cameras.size());
  Tensor out = Tensor::empty(views_shape(points.shape(), v, 3));
  float* o = out.data();
  for (int64_t c = 0; c < v; ++c) {
    const Eigen::Matrix3d r = cameras[static_cast<size_t>(c)].rotation_w2c();
    const Eigen::Vector3d pos = cameras[static_cast<size_t>(c)].position();
    for (int64_t i = 0; i < n; ++i) {
      const Eigen::Vector3d xc = r * (Eigen::Vector3d(p[i * 3], p[i * 3 + 1], p[i * 3 + 2]) - pos);
      for (int k = 0; k < 3; ++k) o[(c * n + i) * 3 + k] = static_cast<float>(xc[k]);
    }
  }
  return out;
}

Tensor project_world_noise(const Tensor& noise, const std::vector<Camera>& cameras) {
  const int64_t n = num_points(noise, "project_world_noise");
  M23_CHECK(!cameras.empty(), "project_world_noise: no cameras");
  const Tensor nz = noise.contiguous();
  const float* p = nz.data();
  const int64_t v = static_cast<int64_t>(cameras.size());
  Tensor out = Tensor::empty(views_shape(noise.shape(), v, 2));
  float* o = out.data();
  for (int64_t c = 0; c < v; ++c) {
    const Eigen::Matrix3d r = cameras[static_cast<size_t>(c)].rotation_w2c();
    for (int64_t i = 0; i < n; ++i) {
      const Eigen::Vector3d x = r * Eigen::Vector3d(p[i * 3], p[i * 3 + 1], p[i * 3 + 2]);
      o[(c * n + i) * 2] = static_cast<float>(x.x());
      o[(c * n + i) * 2 + 1] = static_cast<float>(x.y());
    }
  }
  return out;
}

}  // namespace m23::geometry
