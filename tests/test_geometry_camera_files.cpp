// The functions behind `m23-data project` and `m23-data triangulate` (geometry/multiview_files.h):
// the round trip through the files, and failures that write nothing.
#include <doctest/doctest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "geometry/multiview_files.h"
#include "tensor/io_npy.h"
#include "tests/test_geometry_cameras_util.h"

using namespace m23;
using namespace m23::geometry;
using m23::testing::max_abs_diff;
using m23::testing::synthetic_joints;
namespace fs = std::filesystem;

namespace {

struct TmpDir {
  fs::path path;
  TmpDir() {
    static int n = 0;
    path = fs::temp_directory_path() /
           ("m23_test_geocam_files_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
    fs::create_directories(path);
  }
  ~TmpDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

}  // namespace

TEST_CASE("project then triangulate files: the joints come back") {
  TmpDir d;
  const Tensor j = synthetic_joints(90);
  save_npy(d.path / "joints.npy", j);
  CHECK(cameras_path_for(d.path / "out.npy") == d.path / "out.cameras.json");
  for (const char* mode : {"local_motion", "joints"})
    for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
      ProjectOptions opt;
      opt.views = 4;
      opt.seed = 42;
      opt.mode = mode;
      opt.projection = p;
      INFO(mode, " ", std::string(projection_name(p)));
      const CameraSet set = project_file(d.path / "joints.npy", d.path / "out.npy", opt);
      const Tensor kp = load_npy(d.path / "out.npy");
      CHECK(kp.shape() == Shape{4, 90, 22, 2});
      const CameraSet back = load_cameras(d.path / "out.cameras.json");
      CHECK(back.representation == mode);
      CHECK(back.kp_box_size == set.kp_box_size);
      CHECK(back.cameras[0].azimuth() == doctest::Approx(set.cameras[0].azimuth()));
      // The same seed gives the same cameras.
      CHECK(project_file(d.path / "joints.npy", d.path / "again.npy", opt).cameras[1].azimuth() ==
            set.cameras[1].azimuth());
      const Shape s = triangulate_file(d.path / "out.npy", d.path / "out.cameras.json", d.path / "back.npy");
      CHECK(s == Shape{90, 22, 3});
      CHECK(max_abs_diff(load_npy(d.path / "back.npy"), j) < 1e-5);
    }
  // Height normalisation on request.
  TriangulateFileOptions hn;
  hn.height_normalization = true;
  triangulate_file(d.path / "out.npy", d.path / "out.cameras.json", d.path / "hn.npy", hn);
  CHECK(load_npy(d.path / "hn.npy").shape() == Shape{90, 22, 3});
}

TEST_CASE("project/triangulate files: bad input is an error and writes nothing") {
  TmpDir d;
  save_npy(d.path / "bad_shape.npy", Tensor::zeros({10, 21, 3}));
  Tensor nan = synthetic_joints(5);
  nan.set({2, 3, 1}, NAN);
  save_npy(d.path / "nan.npy", nan);
  ProjectOptions opt;
  CHECK_ERROR(project_file(d.path / "bad_shape.npy", d.path / "o.npy", opt),
              "expected joints (F, 22, 3), got (10, 21, 3)");
  CHECK_ERROR(project_file(d.path / "nan.npy", d.path / "o.npy", opt), "element 142 is not finite");
  CHECK_ERROR(project_file(d.path / "missing.npy", d.path / "o.npy", opt), "missing.npy");
  opt.mode = "pixels";
  save_npy(d.path / "j.npy", synthetic_joints(5));
  CHECK_ERROR(project_file(d.path / "j.npy", d.path / "o.npy", opt), "mode 'pixels'");
  opt = ProjectOptions();
  opt.projection = Projection::Perspective;
  opt.mode = "joints";
  opt.distance = 0.01;  // the cameras sit inside the body
  CHECK_ERROR(project_file(d.path / "j.npy", d.path / "o.npy", opt), "behind perspective camera");
  CHECK(!fs::exists(d.path / "o.npy"));
  CHECK(!fs::exists(d.path / "o.cameras.json"));

  project_file(d.path / "j.npy", d.path / "p.npy", ProjectOptions());
  save_npy(d.path / "three_views.npy", load_npy(d.path / "p.npy").slice(0, 0, 3));
  CHECK_ERROR(triangulate_file(d.path / "three_views.npy", d.path / "p.cameras.json", d.path / "t.npy"),
              "has 3 views but");
  save_npy(d.path / "flat.npy", Tensor::zeros({4, 5, 44}));
  CHECK_ERROR(triangulate_file(d.path / "flat.npy", d.path / "p.cameras.json", d.path / "t.npy"),
              "expected 2D points (V, F, P, 2)");
  std::ofstream(d.path / "broken.json") << "{\"format\": \"m23-cameras\", \"version\": 1, \"cameras\": []}";
  CHECK_ERROR(triangulate_file(d.path / "p.npy", d.path / "broken.json", d.path / "t.npy"),
              "broken.json: top level: missing field 'projection'");
  Tensor nan2d = load_npy(d.path / "p.npy");
  nan2d.set({1, 2, 3, 0}, NAN);
  save_npy(d.path / "nan2d.npy", nan2d);
  CHECK_ERROR(triangulate_file(d.path / "nan2d.npy", d.path / "p.cameras.json", d.path / "t.npy"),
              "is not finite");
  CHECK(!fs::exists(d.path / "t.npy"));
}
