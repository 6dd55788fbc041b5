// m23-data render IN.npy -o OUT.gif|OUT.png [--views N] [--fps 20] [--frame K] [--size W H]
//   joints (F, 22, 3) -> an animated GIF of every frame, or a PNG of frame K (default: a contact
//   sheet of 8 frames): stick figure, ground grid, root trajectory, N views side by side
//   (geometry/render.h). Written atomically; nothing is written on error.
#include <fmt/format.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "apps/data/frame_rate.h"
#include "render/render.h"
#include "tensor/io_npy.h"

namespace {

using namespace m23;

struct RenderArgs {
  std::string in, out;
  render::RenderOptions opt;
  int64_t frame = -1;
  std::vector<int> size{320, 320};
  std::optional<double> fps;
};

void run_render(RenderArgs a) {
  a.opt.fps = data_cli::joints_fps(a.in, a.fps, "render");
  const Tensor joints = load_npy(a.in);
  M23_CHECK(joints.ndim() == 3 && joints.size(0) >= 1 && joints.size(1) == 22 && joints.size(2) == 3,
            "render: {}: expected joints of shape (F, 22, 3), got {}", a.in, joints.shape());
  M23_CHECK(a.frame < joints.size(0), "render: {}: --frame {} outside the clip's {} frames", a.in, a.frame,
            joints.size(0));
  a.opt.width = a.size[0];
  a.opt.height = a.size[1];
  try {
    render::render_motion(joints, a.out, a.opt, a.frame);
  } catch (const Error& e) {
    throw Error(fmt::format("render: {}: {}", a.in, e.what()));
  }
  fmt::print("render: {} {} -> {} ({} view{})\n", a.in, joints.shape(), a.out, a.opt.views,
             a.opt.views > 1 ? "s" : "");
}

const data_cli::Registrar kRender(
    "render", "joints (F,22,3) .npy -> animated GIF or PNG (stick figure, grid, trajectory)",
    [](CLI::App& sub) {
      auto a = std::make_shared<RenderArgs>();
      sub.add_option("IN", a->in, "joints .npy, (F, 22, 3): SMPL-22 order, metres, y up")->required();
      sub.add_option("-o,--output", a->out, ".gif (every frame) or .png (one frame or a contact sheet)")
          ->required();
      sub.add_option("--views", a->opt.views, "views side by side, evenly around the clip")
          ->capture_default_str()
          ->check(CLI::Range(1, 16));
      sub.add_option(
             "--fps", a->fps,
             "frame rate of IN (GIF timing); default: IN.json's 'fps' (m23-sample and m23-data write it), "
             "else 20. Given and different from IN.json's: an error")
          ->check(m23::apps::kPositive);
      sub.add_option("--frame", a->frame, "PNG: this frame only (default: a contact sheet of 8 frames)")
          ->check(m23::apps::kNonNegative);
      sub.add_option("--size", a->size, "pixels per view: WIDTH HEIGHT")
          ->expected(2)
          ->capture_default_str()
          ->check(CLI::Range(16, 4096));
      sub.add_option("--azimuth", a->opt.azimuth_deg, "azimuth of view 0 in degrees (0 = from +z, the front)")
          ->capture_default_str();
      sub.add_option("--elevation", a->opt.elevation_deg, "camera elevation in degrees")
          ->capture_default_str()
          ->check(CLI::Range(-89.0, 89.0));
      sub.add_flag(
          "--fixed-camera", [a](int64_t) { a->opt.follow = false; },
          "look at the whole clip from a fixed camera (default: the camera follows the root)");
      sub.callback([a] { run_render(*a); });
    });

}  // namespace
