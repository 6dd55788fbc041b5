// m23-data recover IN.npy -o OUT.npy [--from ric|rot] [--fps F]
//   HumanML3D features (F, 263) or (B, F, 263) -> joints (F, 22, 3) or (B, F, 22, 3) at 20 fps, by
//   HumanML3D's recover_from_ric (integrated root + root-relative positions) or, with --from rot,
//   recover_from_rot (the same root + forward kinematics of the 6D rotations on the reference
//   skeleton). --fps resamples the recovered joints linearly from 20 fps.
#include <memory>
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

struct RecoverArgs {
  std::string in, out, from = "ric";
  double fps = 20.0;
};

void run_recover(const RecoverArgs& a) {
  using namespace m23;
  const Tensor feat = load_npy(a.in);
  const bool ok =
      (feat.ndim() == 2 || (feat.ndim() == 3 && a.from == "ric")) && feat.size(-1) == geometry::hml::kDim;
  M23_CHECK(ok, "recover: {}: expected features of shape (F, 263){}, got {}", a.in,
            a.from == "ric" ? " or (B, F, 263)" : "", feat.shape());
  M23_CHECK(feat.size(-2) >= 1, "recover: {}: no frames (shape {})", a.in, feat.shape());
  data_cli::require_finite(feat, a.in, "recover");
  Tensor joints = a.from == "ric" ? geometry::recover_from_ric(feat) : geometry::recover_from_rot(feat);
  if (a.fps != 20.0) {
    if (joints.ndim() == 3) {
      joints = geometry::resample_rate(joints, 20.0, a.fps);
    } else {  // (B, F, 22, 3): resample each clip
      Tensor out;
      for (int64_t b = 0; b < joints.size(0); ++b) {
        const Tensor r = geometry::resample_rate(joints.select(0, b), 20.0, a.fps);
        if (!out.defined()) out = Tensor::empty({joints.size(0), r.size(0), r.size(1), r.size(2)});
        out.select(0, b).copy_(r);
      }
      joints = out;
    }
  }
  save_npy(a.out, joints);
  if (joints.ndim() == 3) data_cli::write_fps_sidecar(a.out, a.fps > 0 ? a.fps : 20.0, "recover");
  fmt::print("recover: {} {} -> {} {}\n", a.in, feat.shape(), a.out, joints.shape());
}

const m23::data_cli::Registrar kRecover(
    "recover", "HumanML3D 263-dim features (F,263) .npy -> joints (F,22,3)", [](CLI::App& sub) {
      auto a = std::make_shared<RecoverArgs>();
      sub.add_option("IN", a->in, "features .npy, (F, 263) or (B, F, 263)")->required();
      sub.add_option("-o,--output", a->out, "joints .npy to write, (F, 22, 3) float32 (atomically)")
          ->required();
      sub.add_option(
             "--from", a->from,
             "ric: root-relative positions (HumanML3D's recover_from_ric); rot: 6D rotations and forward "
             "kinematics on the reference skeleton, (F, 263) only")
          ->capture_default_str()
          ->check(CLI::IsMember({"ric", "rot"}));
      sub.add_option("--fps", a->fps, "frame rate of the output (resampled linearly from 20 fps)")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.callback([a] { run_recover(*a); });
    });

}  // namespace
