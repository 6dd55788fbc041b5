#include "geometry/multiview_files.h"

#include <cmath>

#include "geometry/local_motion.h"
#include "geometry/projection.h"
#include "geometry/triangulation.h"
#include "tensor/error.h"
#include "tensor/io_npy.h"
#include "tensor/rng.h"

namespace m23::geometry {
namespace {

// Writes the cameras, then the array; removes the cameras again if the array fails.
void write_pair(const std::filesystem::path& out_npy, const Tensor& data,
                const std::filesystem::path& cams_path, const CameraSet& set) {
  save_cameras(cams_path, set);
  try {
    save_npy(out_npy, data);
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(cams_path, ec);
    throw;
  }
}

void check_finite(const Tensor& t, const std::string& what) {
  const Tensor c = t.contiguous();
  for (int64_t i = 0; i < c.numel(); ++i)
    M23_CHECK(std::isfinite(c.data()[i]), "{}: element {} is not finite ({})", what, i, c.data()[i]);
}

}  // namespace

std::filesystem::path cameras_path_for(const std::filesystem::path& out_npy) {
  std::filesystem::path p = out_npy;
  if (p.extension() == ".npy") p.replace_extension();
  p += ".cameras.json";
  return p;
}

CameraSet project_file(const std::filesystem::path& in_npy, const std::filesystem::path& out_npy,
                       const ProjectOptions& opt) {
  M23_CHECK(opt.views >= 1, "project: {} views: must be >= 1", opt.views);
  M23_CHECK(opt.mode == "local_motion" || opt.mode == "joints",
            "project: mode '{}' is neither 'local_motion' nor 'joints'", opt.mode);
  const Tensor joints = load_npy(in_npy);
  M23_CHECK(joints.ndim() == 3 && joints.size(1) == kJoints && joints.size(2) == 3 && joints.size(0) >= 1,
            "project: {}: expected joints (F, 22, 3), got {}", in_npy.string(), joints.shape().str());
  check_finite(joints, "project: " + in_npy.string());
  const std::filesystem::path cams_path = cameras_path_for(out_npy);
  M23_CHECK(cams_path != in_npy && out_npy != in_npy, "project: the output {} would overwrite the input",
            out_npy.string());

  Generator gen(opt.seed);
  CameraSampling cs;
  cs.views = opt.views;
  cs.distance = opt.distance;
  cs.elevation_deg = opt.elevation_deg;
  CameraSet set;
  set.projection = opt.projection;
  set.origin = Eigen::Vector3d(joints.at({0, 0, 0}), joints.at({0, 0, 1}), joints.at({0, 0, 2}));
  Tensor out;
  if (opt.mode == "local_motion") {
    set.cameras = sample_multiview_cameras(gen, cs);
    const LocalMotion2D lm = local_motion_2d(joints, set.cameras, opt.projection, gen);
    set.representation = "local_motion";
    set.kp_box_size = lm.box_size;
    out = lm.x;
  } else {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    const int64_t f = joints.size(0);
    for (int64_t t = 0; t < f; ++t)
      mean += Eigen::Vector3d(joints.at({t, 0, 0}), joints.at({t, 0, 1}), joints.at({t, 0, 2})) / double(f);
    set.cameras = sample_multiview_cameras(gen, cs, mean);
    set.representation = "joints";
    out = project_points(joints, set.cameras, opt.projection);
  }
  write_pair(out_npy, out, cams_path, set);
  return set;
}

Shape triangulate_file(const std::filesystem::path& in2d_npy, const std::filesystem::path& cameras_json,
                       const std::filesystem::path& out_npy, const TriangulateFileOptions& opt) {
  const CameraSet set = load_cameras(cameras_json);
  const Tensor kp = load_npy(in2d_npy);
  M23_CHECK(kp.ndim() == 4 && kp.size(3) == 2, "triangulate: {}: expected 2D points (V, F, P, 2), got {}",
            in2d_npy.string(), kp.shape().str());
  M23_CHECK(kp.size(0) == set.size(), "triangulate: {} has {} views but {} has {} cameras", in2d_npy.string(),
            kp.size(0), cameras_json.string(), set.size());
  M23_CHECK(out_npy != in2d_npy && out_npy != cameras_json,
            "triangulate: the output {} would overwrite an input", out_npy.string());
  Tensor out;
  try {
    if (set.representation == "local_motion") {
      M23_CHECK(kp.size(2) == kLocalPoints, "expected the 22-point local motion (V, F, 22, 2), got {}",
                kp.shape().str());
      RecoverOptions ro;
      ro.box_size = set.kp_box_size;
      ro.origin = set.origin;
      ro.height_norm = opt.height_normalization ? HeightNorm::Frame : HeightNorm::None;
      out = recover_joints(kp, set.cameras, set.projection, ro);
    } else {
      M23_CHECK(!opt.height_normalization || kp.size(2) >= 16,
                "height normalisation needs the SMPL-22 joints, got {} points", kp.size(2));
      out = triangulate(kp, set.cameras, set.projection);
      if (opt.height_normalization) out = height_normalize(out).points;
    }
  } catch (const Error& e) {
    throw Error(
        fmt::format("triangulate: {} with {}: {}", in2d_npy.string(), cameras_json.string(), e.what()));
  }
  save_npy(out_npy, out);
  return out.shape();
}

}  // namespace m23::geometry
