// m23-data triangulate IN2D.npy --cameras CAMS.json -o OUT.npy [--height-norm]
//   2D (V, F, P, 2) + the cameras `m23-data project` wrote -> joints (F, 22, 3) (SPEC §5;
//   geometry/multiview_files.h).
#include <fmt/format.h>

#include <memory>
#include <string>

#include "apps/data/command.h"
#include "geometry/multiview_files.h"

namespace {

struct TriangulateArgs {
  std::string in, cameras, out;
  m23::geometry::TriangulateFileOptions opt;
};

void run_triangulate(const TriangulateArgs& a) {
  const m23::Shape s = m23::geometry::triangulate_file(a.in, a.cameras, a.out, a.opt);
  fmt::print("triangulate: {} with {} -> {} {}\n", a.in, a.cameras, a.out, s.str());
}

const m23::data_cli::Registrar kTriangulate(
    "triangulate", "2D (V,F,22,2) .npy + cameras JSON -> joints (F,22,3)", [](CLI::App& sub) {
      auto a = std::make_shared<TriangulateArgs>();
      sub.add_option("IN2D", a->in, "2D points .npy, (V, F, P, 2), as `m23-data project` writes")->required();
      sub.add_option("--cameras", a->cameras, "cameras JSON (e.g. OUT.cameras.json from `m23-data project`)")
          ->required();
      sub.add_option("-o,--output", a->out, "joints .npy to write, (F, 22, 3) float32 (atomically)")
          ->required();
      sub.add_flag("--height-norm", a->opt.height_normalization,
                   "scale every frame to the SMPL neutral height 1.6787 m (SPEC §5)");
      sub.callback([a] { run_triangulate(*a); });
    });

}  // namespace
