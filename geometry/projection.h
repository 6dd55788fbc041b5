#pragma once
// Projection of 3D points into a set of cameras (geometry/camera.h), and the world-space noise of
// the multi-view diffusion stage (SPEC §4): one 3D noise draw mapped into every view, so that the
// per-view noises are consistent with one 3D point cloud.
#include <vector>

#include "geometry/camera.h"
#include "tensor/tensor.h"

namespace m23::geometry {

// points (..., 3) world coordinates -> (V, ..., 2) pixel coordinates in each camera
// (orthographic or perspective, see geometry/camera.h). Throws on non-finite input naming the
// element, and (perspective) on a point behind a camera. Parallel over points (OpenMP).
Tensor project_points(const Tensor& points, const std::vector<Camera>& cameras, Projection projection);

// points (..., 3) -> (V, ..., 3) camera coordinates X_c = R_w2c (X - position).
Tensor to_camera_coords(const Tensor& points, const std::vector<Camera>& cameras);

// noise (..., 3), e.g. (F*22, 3) from randn -> (V, ..., 2): the x, y of R_w2c n in each view. The
// translation of world-to-camera is left out: noise is a displacement, not a point (for cameras
// looking at the origin the published code's apply_T_on_points gives the same x, y, since the
// translation of T_w2c is (0, 0, d)).
Tensor project_world_noise(const Tensor& noise, const std::vector<Camera>& cameras);

}  // namespace m23::geometry
