#include "geometry/frame_array.h"

namespace m23::geometry {
namespace {

template <class T, int C>
FrameArray<T> from_tensor(const Tensor& t, std::string_view what) {
  M23_CHECK(t.defined() && t.ndim() == 3 && t.size(2) == C, "{}: expected shape (F, J, {}), got {}", what, C,
            t.defined() ? t.shape() : Shape{});
  const Tensor c = t.detach().contiguous();
  FrameArray<T> out(t.size(0), t.size(1), T::Zero());
  const float* p = c.data();
  for (size_t i = 0; i < out.data.size(); ++i)
    for (int k = 0; k < C; ++k) out.data[i][k] = p[i * C + static_cast<size_t>(k)];
  return out;
}

template <class T, int C>
Tensor as_tensor(const FrameArray<T>& a) {
  Tensor t = Tensor::empty({a.frames, a.joints, C});
  float* p = t.data();
  for (size_t i = 0; i < a.data.size(); ++i)
    for (int k = 0; k < C; ++k) p[i * C + static_cast<size_t>(k)] = static_cast<float>(a.data[i][k]);
  return t;
}

}  // namespace

Positions positions_from_tensor(const Tensor& t, std::string_view what) {
  return from_tensor<Vec3, 3>(t, what);
}
Tensor to_tensor(const Positions& p) { return as_tensor<Vec3, 3>(p); }
Rotations rotations_from_tensor(const Tensor& t, std::string_view what) {
  return from_tensor<Quat, 4>(t, what);
}
Tensor to_tensor(const Rotations& q) { return as_tensor<Quat, 4>(q); }

}  // namespace m23::geometry
