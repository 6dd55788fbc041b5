// m23-data amc2joints SKEL.asf IN.amc -o OUT.npy [--fps 20] [--source-fps 120] [--map cmu]
//   an Acclaim skeleton and motion (CMU, HDM05) -> SMPL-22 joints (F, 22, 3) in HumanML3D's
//   conventions (metres, y up, floor at 0, frame 0 at the origin facing +z), resampled linearly.
//   AMC files store no frame rate: CMU and HDM05 record at 120 fps.
#include <fmt/format.h>

#include <memory>
#include <string>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "apps/data/frame_rate.h"
#include "geometry/amc.h"
#include "geometry/resample.h"
#include "geometry/retarget.h"
#include "tensor/io_npy.h"

namespace {

using namespace m23;

struct Amc2JointsArgs {
  std::string asf, amc, out, map = "cmu";
  double fps = 20, source_fps = 120;
};

void run_amc2joints(const Amc2JointsArgs& a) {
  const geometry::Asf asf = geometry::read_asf(a.asf);
  const geometry::Amc amc = geometry::read_amc(a.amc, asf);
  M23_CHECK(amc.num_frames >= 1, "amc2joints: {}: the file has no frames", a.amc);
  const geometry::JointMap& map = geometry::joint_map(a.map);
  // amc_world_positions is in metres already.
  Tensor joints = geometry::to_humanml3d_convention(geometry::map_to_smpl22(
      geometry::amc_world_positions(asf, amc), geometry::amc_joint_names(asf), map, 1.0, a.asf));
  if (a.fps > 0 && std::abs(a.fps - a.source_fps) > 1e-9 * a.fps)
    joints = geometry::resample_rate(joints, a.source_fps, a.fps);
  save_npy(a.out, joints);
  data_cli::write_fps_sidecar(a.out, a.fps > 0 ? a.fps : a.source_fps, "amc2joints");
  fmt::print("amc2joints: {} ({} frames at {:.4g} fps) -> {} {}\n", a.amc, amc.num_frames, a.source_fps,
             a.out, joints.shape());
}

const data_cli::Registrar kAmc2Joints(
    "amc2joints", "ASF skeleton + AMC motion -> SMPL-22 joints (F,22,3) .npy in HumanML3D conventions",
    [](CLI::App& sub) {
      auto a = std::make_shared<Amc2JointsArgs>();
      sub.add_option("SKEL", a->asf, "ASF skeleton file")->required();
      sub.add_option("IN", a->amc, "AMC motion file of that skeleton")->required();
      sub.add_option("-o,--output", a->out, "joints .npy to write, (F, 22, 3) float32 metres (atomically)")
          ->required();
      sub.add_option("--fps", a->fps, "frame rate of the output (linear resampling); 0 keeps the source rate")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--source-fps", a->source_fps, "frame rate of the AMC (not stored in the file)")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_option("--map", a->map, "joint map of the skeleton's bone names (cmu = hdm05)")
          ->capture_default_str();
      sub.callback([a] { run_amc2joints(*a); });
    });

}  // namespace
