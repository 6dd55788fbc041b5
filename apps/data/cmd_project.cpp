// m23-data project IN.npy --views 4 --seed S -o OUT.npy [--perspective] [--mode local_motion|joints]
//   joints (F, 22, 3) -> 2D (V, F, 22, 2) in V virtual cameras (SPEC §1-§2), and OUT.cameras.json
//   beside it (geometry/multiview_files.h).
#include <fmt/format.h>

#include <memory>
#include <string>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "geometry/multiview_files.h"

namespace {

struct ProjectArgs {
  std::string in, out, mode = "local_motion";
  bool perspective = false;
  m23::geometry::ProjectOptions opt;
};

void run_project(ProjectArgs& a) {
  using namespace m23::geometry;
  a.opt.mode = a.mode;
  a.opt.projection = a.perspective ? Projection::Perspective : Projection::Orthographic;
  const CameraSet set = project_file(a.in, a.out, a.opt);
  fmt::print("project: {} -> {} ({} {} views, {}{}) and {}\n", a.in, a.out, set.size(),
             projection_name(set.projection), set.representation,
             set.kp_box_size > 0 ? fmt::format(", box {:.2f} px", set.kp_box_size) : "",
             cameras_path_for(a.out).string());
}

const m23::data_cli::Registrar kProject(
    "project", "joints (F,22,3) .npy -> 2D (V,F,22,2) in V virtual cameras + OUT.cameras.json",
    [](CLI::App& sub) {
      auto a = std::make_shared<ProjectArgs>();
      sub.add_option("IN", a->in, "joint positions .npy, (F, 22, 3): SMPL-22 order, metres, y up")
          ->required();
      sub.add_option("-o,--output", a->out,
                     "2D .npy to write, (V, F, 22, 2) float32; the cameras go to OUT.cameras.json")
          ->required();
      sub.add_option("--views", a->opt.views, "number of cameras V, azimuths phi0 + i 360/V")
          ->capture_default_str()
          ->check(CLI::Range(1, 64));
      sub.add_option("--seed", a->opt.seed,
                     "seed of phi0 ~ U(0, 2 pi) and the normalisation's reference view")
          ->capture_default_str();
      sub.add_option("--mode", a->mode,
                     "local_motion: 21 root-relative joints + the next root, normalised (the model's 44 "
                     "channels), cameras following the root; joints: every joint in pixels, fixed cameras "
                     "around the mean root")
          ->capture_default_str()
          ->check(CLI::IsMember({"local_motion", "joints"}));
      sub.add_flag("--perspective", a->perspective,
                   "perspective cameras (default: orthographic, as the model)");
      sub.add_option("--distance", a->opt.distance, "camera distance (m)")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_option("--elevation", a->opt.elevation_deg, "camera elevation (degrees)")
          ->capture_default_str()
          ->check(CLI::Range(-89.0, 89.0));
      sub.callback([a] { run_project(*a); });
    });

}  // namespace
