#pragma once
// FrameArray<T>: a (F, J) grid of small Eigen values in double precision, frame-major (element
// (f, j) at index f·J + j) — joint positions (T = Vec3) or rotations (T = Quat) of a motion.
// The geometry code computes in double on these and converts from/to float32 Tensors at its edges.
#include <cstdint>
#include <string_view>
#include <vector>

#include "geometry/rotation.h"
#include "tensor/error.h"
#include "tensor/tensor.h"

namespace m23::geometry {

template <class T>
struct FrameArray {
  int64_t frames = 0, joints = 0;
  std::vector<T> data;

  FrameArray() = default;
  FrameArray(int64_t f, int64_t j, const T& fill)
      : frames(f), joints(j), data(static_cast<size_t>(f * j), fill) {}

  T& operator()(int64_t f, int64_t j) { return data[static_cast<size_t>(f * joints + j)]; }
  const T& operator()(int64_t f, int64_t j) const { return data[static_cast<size_t>(f * joints + j)]; }
  // The J values of frame f.
  T* frame(int64_t f) { return data.data() + f * joints; }
  const T* frame(int64_t f) const { return data.data() + f * joints; }
};

using Positions = FrameArray<Vec3>;  // (F, J, 3)
using Rotations = FrameArray<Quat>;  // (F, J, 4), (w, x, y, z)

// (F, J, 3) float32 tensor -> Positions. `what` names the argument in errors.
Positions positions_from_tensor(const Tensor& t, std::string_view what = "positions");
Tensor to_tensor(const Positions& p);  // (F, J, 3)
// (F, J, 4) float32 tensor -> Rotations.
Rotations rotations_from_tensor(const Tensor& t, std::string_view what = "rotations");
Tensor to_tensor(const Rotations& q);  // (F, J, 4)

}  // namespace m23::geometry
