#include "geometry/local_motion.h"

#include <algorithm>
#include <cmath>

#include "geometry/projection.h"
#include "tensor/error.h"
#include "tensor/shape_str.h"

namespace m23::geometry {

Tensor local_motion_3d(const Tensor& joints) {
  M23_CHECK(joints.defined() && joints.ndim() == 3 && joints.size(1) == kJoints && joints.size(2) == 3 &&
                joints.size(0) >= 1,
            "local_motion_3d: joints must be (F >= 1, 22, 3), got {}", shape_str(joints));
  const int64_t f = joints.size(0);
  const Tensor j = joints.contiguous();
  const float* p = j.data();
  Tensor out = Tensor::empty({f, kJoints + 1, 3});
  float* o = out.data();
  for (int64_t t = 0; t < f; ++t) {
    const float* root = p + t * kJoints * 3;
    const float* next = p + std::min(t + 1, f - 1) * kJoints * 3;
    float* ot = o + t * (kJoints + 1) * 3;
    for (int k = 0; k < 3; ++k) {
      ot[k] = 0.0f;
      for (int jj = 1; jj < kJoints; ++jj) ot[jj * 3 + k] = root[jj * 3 + k] - root[k];
      ot[kJoints * 3 + k] = next[k] - root[k];
    }
  }
  return out;
}

NormalizedKeypoints normalize_kp_2d(const Tensor& kp, int ref_view) {
  M23_CHECK(kp.defined() && kp.ndim() == 4 && kp.size(3) == 2 && kp.size(2) >= 2 && kp.size(1) >= 1,
            "normalize_kp_2d: keypoints must be (V, F, P >= 2, 2), got {}", shape_str(kp));
  const int64_t v = kp.size(0), f = kp.size(1), np = kp.size(2);
  M23_CHECK(ref_view >= 0 && ref_view < v, "normalize_kp_2d: reference view {} out of range for {} views",
            ref_view, v);
  const Tensor c = kp.contiguous();
  const float* p = c.data();
  for (int64_t i = 0; i < c.numel(); ++i)
    M23_CHECK(std::isfinite(p[i]),
              "normalize_kp_2d: keypoint value {} (view {}, frame {}, point {}) is not finite", p[i],
              i / (f * np * 2), i / (np * 2) % f, i / 2 % np);
  NormalizedKeypoints out;
  out.ref_view = ref_view;
  out.centre = Tensor::empty({f, 2});
  float* ctr = out.centre.data();
  double size = 0.0;  // max over frames and axes of 2 |kp - centre|
  for (int64_t t = 0; t < f; ++t) {
    const float* q = p + (ref_view * f + t) * np * 2;
    ctr[t * 2] = q[0];
    ctr[t * 2 + 1] = q[1];
    for (int64_t j = 0; j < np; ++j)
      for (int k = 0; k < 2; ++k) size = std::max(size, 2.0 * std::abs(double(q[j * 2 + k]) - double(q[k])));
  }
  M23_CHECK(size > 0,
            "normalize_kp_2d: every point of the reference view {} is on its root: the box has size 0",
            ref_view);
  out.box_size = kBoxScaleFactor * size;
  out.kp = Tensor::empty(kp.shape());
  float* o = out.kp.data();
  const double s = 2.0 / out.box_size;
  for (int64_t vv = 0; vv < v; ++vv)
    for (int64_t t = 0; t < f; ++t)
      for (int64_t j = 0; j < np; ++j)
        for (int k = 0; k < 2; ++k) {
          const int64_t i = ((vv * f + t) * np + j) * 2 + k;
          o[i] = static_cast<float>((double(p[i]) - double(ctr[t * 2 + k])) * s);
        }
  return out;
}

NormalizedKeypoints normalize_kp_2d(const Tensor& kp, Generator& gen) {
  M23_CHECK(kp.defined() && kp.ndim() == 4, "normalize_kp_2d: keypoints must be (V, F, P, 2), got {}",
            shape_str(kp));
  const int64_t v = kp.size(0);
  const double u = uniform_at(gen.seed(), gen.reserve(1));
  return normalize_kp_2d(kp, static_cast<int>(std::min<int64_t>(v - 1, static_cast<int64_t>(u * double(v)))));
}

Tensor denormalize_kp_2d(const Tensor& x, double box_size, double cx, double cy) {
  M23_CHECK(x.defined() && x.ndim() >= 1 && x.size(-1) == 2, "denormalize_kp_2d: expected (..., 2), got {}",
            shape_str(x));
  M23_CHECK(std::isfinite(box_size) && box_size > 0, "denormalize_kp_2d: box size {} must be > 0", box_size);
  const Tensor c = x.contiguous();
  const float* p = c.data();
  Tensor out = Tensor::empty(x.shape());
  float* o = out.data();
  const double h = box_size / 2.0;
  for (int64_t i = 0; i < c.numel(); i += 2) {
    o[i] = static_cast<float>(double(p[i]) * h + cx);
    o[i + 1] = static_cast<float>(double(p[i + 1]) * h + cy);
  }
  return out;
}

std::vector<Camera> root_following(const std::vector<Camera>& cameras) {
  std::vector<Camera> out;
  out.reserve(cameras.size());
  for (const Camera& c : cameras) out.push_back(c.retargeted(Eigen::Vector3d::Zero()));
  return out;
}

LocalMotion2D local_motion_2d(const Tensor& joints, const std::vector<Camera>& cameras, Projection projection,
                              int ref_view) {
  const Tensor local = local_motion_3d(joints);                                  // (F, 23, 3)
  const Tensor kp = project_points(local, root_following(cameras), projection);  // (V, F, 23, 2)
  NormalizedKeypoints n = normalize_kp_2d(kp, ref_view);
  LocalMotion2D out;
  out.x = n.kp.slice(2, 1, kJoints + 1).contiguous();  // drop the root: (V, F, 22, 2)
  out.box_size = n.box_size;
  out.ref_view = ref_view;
  return out;
}

LocalMotion2D local_motion_2d(const Tensor& joints, const std::vector<Camera>& cameras, Projection projection,
                              Generator& gen) {
  M23_CHECK(!cameras.empty(), "local_motion_2d: no cameras");
  const double u = uniform_at(gen.seed(), gen.reserve(1));
  const int64_t v = static_cast<int64_t>(cameras.size());
  return local_motion_2d(joints, cameras, projection,
                         static_cast<int>(std::min<int64_t>(v - 1, static_cast<int64_t>(u * double(v)))));
}

}  // namespace m23::geometry
