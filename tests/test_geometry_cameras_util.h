#pragma once
// Shared by the camera and triangulation tests (test_geometry_camera*.cpp,
// test_geometry_triangulation.cpp): a synthetic SMPL-22-like motion; error messages and tensor
// differences are tests/test_util.h's.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "geometry/camera.h"
#include "tensor/error.h"
#include "tensor/tensor.h"
#include "tests/test_util.h"

namespace m23::testing {

// (F, 22, 3): a rest pose of the SMPL-22 joints (y up, facing +z) that sways joint by joint, with
// the root walking along +z and turning slowly. Deterministic.
inline Tensor synthetic_joints(int64_t frames) {
  static const float rest[22][3] = {
      {0.00f, 0.95f, 0.00f},   {0.08f, 0.86f, 0.00f},  {-0.08f, 0.86f, 0.00f}, {0.00f, 1.07f, 0.00f},
      {0.10f, 0.48f, 0.01f},   {-0.10f, 0.48f, 0.01f}, {0.00f, 1.20f, 0.02f},  {0.10f, 0.08f, -0.02f},
      {-0.10f, 0.08f, -0.02f}, {0.00f, 1.26f, 0.03f},  {0.11f, 0.02f, 0.10f},  {-0.11f, 0.02f, 0.10f},
      {0.00f, 1.48f, 0.00f},   {0.08f, 1.38f, 0.00f},  {-0.08f, 1.38f, 0.00f}, {0.00f, 1.60f, 0.04f},
      {0.18f, 1.40f, 0.00f},   {-0.18f, 1.40f, 0.00f}, {0.43f, 1.38f, -0.02f}, {-0.43f, 1.38f, -0.02f},
      {0.67f, 1.38f, 0.00f},   {-0.67f, 1.38f, 0.00f}};
  Tensor j = Tensor::empty({frames, 22, 3});
  float* p = j.data();
  for (int64_t t = 0; t < frames; ++t) {
    const double yaw = 0.004 * static_cast<double>(t), c = std::cos(yaw), s = std::sin(yaw);
    const double rx = 0.3 * std::sin(0.05 * t), rz = 0.03 * t, ry = 0.02 * std::sin(0.3 * t);
    for (int k = 0; k < 22; ++k) {
      const double x = rest[k][0] + 0.05 * std::sin(0.21 * t + k),
                   y = rest[k][1] + 0.03 * std::cos(0.17 * t + 2 * k);
      const double z = rest[k][2] + 0.06 * std::sin(0.13 * t + 3 * k);
      p[(t * 22 + k) * 3 + 0] = static_cast<float>(c * x + s * z + rx);
      p[(t * 22 + k) * 3 + 1] = static_cast<float>(y + ry);
      p[(t * 22 + k) * 3 + 2] = static_cast<float>(-s * x + c * z + rz);
    }
  }
  return j;
}

}  // namespace m23::testing
