// m23-data bvh2joints IN.bvh -o OUT.npy [--fps 20] [--map auto|bandai|cmu|smpl22] [--metres-per-unit S]
//   a BVH file of any skeleton that a joint map knows -> SMPL-22 joints (F, 22, 3) in HumanML3D's
//   conventions (metres, y up, floor at 0, frame 0 at the origin facing +z), resampled linearly.
// m23-data joints2bvh IN.npy -o OUT.bvh [--fps 20] [--units-per-metre 1]
//   SMPL-22 joints (F, 22, 3) -> a BVH with the HumanML3D hierarchy (geometry/bvh_smpl.h).
// Inputs are checked before anything is written; outputs are written atomically.
#include <fmt/format.h>

#include <cmath>
#include <memory>
#include <optional>
#include <string>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "apps/data/frame_rate.h"
#include "geometry/bvh.h"
#include "geometry/bvh_smpl.h"
#include "geometry/resample.h"
#include "geometry/retarget.h"
#include "tensor/io_npy.h"

namespace {

using namespace m23;

struct Bvh2JointsArgs {
  std::string in, out, map = "auto";
  double fps = 20, metres_per_unit = 0;
};

void run_bvh2joints(const Bvh2JointsArgs& a) {
  const geometry::Bvh b = geometry::read_bvh(a.in);
  M23_CHECK(b.num_frames >= 1, "bvh2joints: {}: the file has no frames", a.in);
  const std::vector<std::string> names = b.joint_names();
  const geometry::JointMap& map =
      a.map == "auto" ? geometry::detect_joint_map(names, a.in) : geometry::joint_map(a.map);
  const double scale = a.metres_per_unit > 0 ? a.metres_per_unit : map.metres_per_unit;
  Tensor joints = geometry::to_humanml3d_convention(
      geometry::map_to_smpl22(geometry::bvh_world_positions(b), names, map, scale, a.in));
  // Frame times are stored rounded ("0.0333333"): snap a rate within 1e-3 of a whole number to it,
  // so that 195 frames at 30 fps give int(195 * 20 / 30) = 130 frames at 20 fps, not 129.
  double src = b.fps();
  if (std::abs(src - std::round(src)) < 1e-3) src = std::round(src);
  if (a.fps > 0 && std::abs(a.fps - src) > 1e-9 * a.fps) joints = geometry::resample_rate(joints, src, a.fps);
  save_npy(a.out, joints);
  data_cli::write_fps_sidecar(a.out, a.fps > 0 ? a.fps : src, "bvh2joints");
  fmt::print("bvh2joints: {} ({} frames at {:.4g} fps, map {}) -> {} {} (+ {})\n", a.in, b.num_frames, src,
             map.name, a.out, joints.shape(), data_cli::fps_sidecar(a.out).filename().string());
}

struct Joints2BvhArgs {
  std::string in, out;
  geometry::SmplBvhOptions opt;
  std::optional<double> fps;
};

void run_joints2bvh(Joints2BvhArgs a) {
  a.opt.fps = data_cli::joints_fps(a.in, a.fps, "joints2bvh");
  const Tensor joints = load_npy(a.in);
  M23_CHECK(joints.ndim() == 3 && joints.size(0) >= 1 && joints.size(1) == 22 && joints.size(2) == 3,
            "joints2bvh: {}: expected joints of shape (F, 22, 3), got {}", a.in, joints.shape());
  geometry::Bvh b;
  try {
    b = geometry::smpl22_to_bvh(joints, a.opt);
  } catch (const Error& e) {
    throw Error(fmt::format("joints2bvh: {}: {}", a.in, e.what()));
  }
  geometry::write_bvh(a.out, b);
  fmt::print("joints2bvh: {} {} -> {} ({} joints, {} frames at {:.4g} fps)\n", a.in, joints.shape(), a.out,
             b.joints.size(), b.num_frames, b.fps());
}

const data_cli::Registrar kBvh2Joints(
    "bvh2joints", "BVH file -> SMPL-22 joints (F,22,3) .npy in HumanML3D conventions", [](CLI::App& sub) {
      auto a = std::make_shared<Bvh2JointsArgs>();
      sub.add_option("IN", a->in, "BVH file (any hierarchy a joint map knows: Bandai-Namco, SMPL-22)")
          ->required();
      sub.add_option("-o,--output", a->out, "joints .npy to write, (F, 22, 3) float32 metres (atomically)")
          ->required();
      sub.add_option("--fps", a->fps, "frame rate of the output (linear resampling); 0 keeps the file's rate")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--map", a->map, "joint map: auto (by the joint names), bandai, cmu, smpl22")
          ->capture_default_str();
      sub.add_option("--metres-per-unit", a->metres_per_unit,
                     "scale of the file's lengths; default: the map's (bandai 0.01, smpl22 1)")
          ->check(m23::apps::kPositive);
      sub.callback([a] { run_bvh2joints(*a); });
    });

const data_cli::Registrar kJoints2Bvh(
    "joints2bvh", "SMPL-22 joints (F,22,3) .npy -> BVH (HumanML3D hierarchy, IK rotations)",
    [](CLI::App& sub) {
      auto a = std::make_shared<Joints2BvhArgs>();
      sub.add_option("IN", a->in, "joints .npy, (F, 22, 3): SMPL-22 order, metres, y up")->required();
      sub.add_option("-o,--output", a->out, "BVH file to write (atomically)")->required();
      sub.add_option("--fps", a->fps,
                     "frame rate of IN (the BVH's frame time is 1/fps); default: IN.json's 'fps' (m23-sample "
                     "and m23-data write it), else 20. Given and different from IN.json's: an error")
          ->check(m23::apps::kPositive);
      sub.add_option("--units-per-metre", a->opt.units_per_metre,
                     "BVH length unit: 1 = metres, 100 = centimetres")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.callback([a] { run_joints2bvh(*a); });
    });

}  // namespace
