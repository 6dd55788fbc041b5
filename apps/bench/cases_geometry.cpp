// geometry cases: triangulating 4 views x 300 frames x 22 joints (the target: under 1 ms
// on 2 threads), orthographic least squares and perspective DLT, from clean projections of a
// random point cloud around the origin (no allocation of note: one output tensor per rep).
#include <cmath>

#include "apps/bench/bench.h"
#include "geometry/camera.h"
#include "geometry/projection.h"
#include "geometry/triangulation.h"
#include "tensor/rng.h"

namespace m23::bench {
namespace {

constexpr int64_t kViews = 4, kFrames = 300, kPoints = 22;

Result run_triangulate(const Options& opt, geometry::Projection projection) {
  Generator gen(0);
  const auto cams = geometry::sample_multiview_cameras(gen);
  const Tensor pts = uniform({kFrames, kPoints, 3}, -1.0f, 1.0f, gen);
  const Tensor kp = geometry::project_points(pts, cams, projection);  // (4, 300, 22, 2)
  Tensor out;
  Result r = time_reps(opt, [&] { out = geometry::triangulate(kp, cams, projection); });
  double err = 0;
  const std::vector<float> a = out.to_vector(), b = pts.to_vector();
  for (size_t i = 0; i < a.size(); ++i) err = std::max(err, double(std::abs(a[i] - b[i])));
  r.impl = "m23-eigen";
  r.extra["views"] = kViews;
  r.extra["points"] = kFrames * kPoints;
  r.extra["max_abs_err"] = err;
  return r;
}

[[maybe_unused]] const bool registered = [] {
  static_cast<void>(Registrar("geometry", "triangulate_4x300x22", [](const Options& o) {
    return run_triangulate(o, geometry::Projection::Orthographic);
  }));
  static_cast<void>(Registrar("geometry", "triangulate_persp_4x300x22", [](const Options& o) {
    return run_triangulate(o, geometry::Projection::Perspective);
  }));
  return true;
}();

}  // namespace
}  // namespace m23::bench
