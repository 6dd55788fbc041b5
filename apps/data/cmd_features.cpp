// m23-data features IN.npy -o OUT.npy [--fps F] [--feet-threshold T]
//   joints (F, 22, 3) -> HumanML3D's 263-dim features (F − 1, 263), as HumanML3D's process_file
//   (geometry/humanml3d.h). Joints not at 20 fps are first resampled linearly to 20 fps (SPEC §8).
#include <cmath>
#include <memory>
#include <optional>
#include <string>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "apps/data/frame_rate.h"
#include "apps/data/npy_checks.h"
#include "geometry/humanml3d.h"
#include "geometry/resample.h"
#include "tensor/error.h"
#include "tensor/io_npy.h"

namespace {

struct FeaturesArgs {
  std::string in, out;
  std::optional<double> fps;
  double feet_threshold = m23::geometry::hml::kFeetThreshold;
  std::string reference;  // joints .npy whose frame 0 gives the target skeleton
};

void run_features(const FeaturesArgs& a) {
  using namespace m23;
  Tensor joints = load_npy(a.in);
  data_cli::require_shape(joints, a.in, "features", "joints", {-1, geometry::hml::kJoints, 3});
  data_cli::require_finite(joints, a.in, "features");
  const double fps = data_cli::joints_fps(a.in, a.fps, "features");
  if (fps != 20.0) joints = geometry::resample_rate(joints, fps, 20.0);
  M23_CHECK(joints.size(0) >= 2, "features: {}: need at least 2 frames at 20 fps, got {}", a.in,
            joints.size(0));
  geometry::FeatureOptions opt;
  opt.feet_threshold = a.feet_threshold;
  if (!a.reference.empty()) {
    const Tensor ref = load_npy(a.reference);
    data_cli::require_shape(ref, a.reference, "features", "reference joints",
                            {-1, geometry::hml::kJoints, 3});
    M23_CHECK(ref.size(0) >= 1, "features: {}: no frames", a.reference);
    opt.target_offsets = geometry::offsets_from_joints(ref, 0);
  }
  const Tensor feat = geometry::joints_to_features(joints, opt);
  save_npy(a.out, feat);
  fmt::print("features: {} ({} frames at 20 fps) -> {} {}\n", a.in, joints.size(0), a.out, feat.shape());
}

const m23::data_cli::Registrar kFeatures(
    "features", "joints (F,22,3) .npy -> HumanML3D 263-dim features (F-1,263)", [](CLI::App& sub) {
      auto a = std::make_shared<FeaturesArgs>();
      sub.add_option("IN", a->in, "joint positions .npy, (F, 22, 3): SMPL-22 order, metres, y up")
          ->required();
      sub.add_option("-o,--output", a->out, "features .npy to write, (F-1, 263) float32 (atomically)")
          ->required();
      sub.add_option(
             "--fps", a->fps,
             "frame rate of IN (default: IN.json's 'fps', as m23-sample and m23-data write it, else 20; "
             "given and different from IN.json's: an error); other than 20, resampled to 20 fps first")
          ->check(m23::apps::kPositive);
      sub.add_option("--feet-threshold", a->feet_threshold,
                     "foot contact when the squared displacement per frame (m^2) is below this")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--reference", a->reference,
                     "joints .npy whose frame 0 sets the target bone lengths (HumanML3D: joints/000021.npy); "
                     "default: those of clip 000021 built in");
      sub.callback([a] { run_features(*a); });
    });

}  // namespace
