// m23-data as people run it: the executable (M23_DATA_EXE) on files, checking exit codes, what
// it writes and what it says. The library functions behind each command are tested on their own
// (test_geometry_*); this checks the command lines: options reach the functions, outputs equal the
// library's results, round trips through files work, and bad input gives exit code 1, one clear
// line naming the file, and leaves an existing output untouched.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

#include "geometry/bvh.h"
#include "geometry/bvh_smpl.h"
#include "geometry/humanml3d.h"
#include "geometry/kinematics.h"
#include "geometry/retarget.h"
#include "geometry/rotation.h"
#include "geometry/skeleton.h"
#include "tensor/io_npy.h"
#include "tests/cli.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;
using m23::testing::CliRun;
using m23::testing::quote;
using m23::testing::slurp;
using m23::testing::TempDir;

namespace {

// Runs `m23-data --threads 2 ARGS` (ARGS already quoted where needed).
CliRun m23_data(const std::string& args) {
  const CliRun r = m23::testing::run_cli(M23_DATA_EXE, "--threads 2 " + args);
  INFO("command: m23-data ", args);
  INFO("stderr: ", r.err);
  return r;
}

// F frames of a skeleton motion with HumanML3D's bone lengths: smooth local rotations by forward
// kinematics, the root walking along +z. Constant bones, so IK -> FK (the BVH writer) is exact.
Tensor skeleton_motion(int64_t F) {
  Tensor local = Tensor::empty({F, 22, 4}), root = Tensor::empty({F, 3}), off = Tensor::empty({22, 3});
  for (int64_t f = 0; f < F; ++f) {
    const double t = static_cast<double>(f) / 20;
    for (int64_t j = 0; j < 22; ++j) {
      const double a = 0.4 * std::sin(2.0 * t + 0.7 * static_cast<double>(j));
      const Vec3 aa = j == 0 ? Vec3(0, 0.2 * std::sin(t), 0) : Vec3(a, 0.5 * a, 0.3 * std::cos(1.3 * t + j));
      const Quat qj = axis_angle_to_quat(aa);
      for (int c = 0; c < 4; ++c) local.set({f, j, c}, static_cast<float>(qj[c]));
    }
    root.set({f, 0}, 0.f);
    root.set({f, 1}, static_cast<float>(0.95 + 0.02 * std::sin(6 * t)));
    root.set({f, 2}, static_cast<float>(1.2 * t));
  }
  for (int64_t j = 0; j < 22; ++j)
    for (int c = 0; c < 3; ++c)
      off.set({j, c}, static_cast<float>(humanml3d_reference_offsets()[static_cast<size_t>(j)][c]));
  return forward_kinematics(local, root, off);
}

// An existing output file that a failing command must leave as it was.
void plant(const fs::path& p) { std::ofstream(p) << "keep me"; }
bool untouched(const fs::path& p) { return slurp(p) == "keep me"; }

}  // namespace

TEST_CASE("m23-data: --help lists every subcommand, each subcommand has --help") {
  const CliRun r = m23_data("--help");
  CHECK(r.code == 0);
  for (const char* sub : {"features", "recover", "project", "triangulate", "bvh2joints", "joints2bvh",
                          "amc2joints", "render"}) {
    INFO("subcommand ", sub);
    CHECK(r.out.find(sub) != std::string::npos);
    const CliRun h = m23_data(std::string(sub) + " --help");
    CHECK(h.code == 0);
    CHECK(h.out.find("-o") != std::string::npos);
  }
  const CliRun none = m23_data("");
  CHECK(none.code != 0);
  const CliRun unknown = m23_data("no-such-command");
  CHECK(unknown.code != 0);
}

TEST_CASE("m23-data features / recover: the files hold the library's results") {
  TempDir dir;
  const Tensor joints = skeleton_motion(60);
  save_npy(dir / "j.npy", joints);
  const CliRun f = m23_data("features " + quote(dir / "j.npy") + " -o " + quote(dir / "f.npy"));
  REQUIRE(f.code == 0);
  const Tensor feat = load_npy(dir / "f.npy");
  CHECK(feat.shape() == Shape{59, 263});
  CHECK(m23::testing::max_abs_diff(feat, joints_to_features(joints)) == 0);

  const CliRun r = m23_data("recover " + quote(dir / "f.npy") + " -o " + quote(dir / "r.npy"));
  REQUIRE(r.code == 0);
  const Tensor rec = load_npy(dir / "r.npy");
  CHECK(rec.shape() == Shape{59, 22, 3});
  CHECK(m23::testing::max_abs_diff(rec, recover_from_ric(feat)) == 0);
  // HumanML3D's processing puts the clip on the floor facing +z with uniform bones; the recovered
  // root still travels ~1.2 m/s along the facing direction over the 59 frames (2.95 s).
  const double travelled =
      std::hypot(rec.at({58, 0, 0}) - rec.at({0, 0, 0}), rec.at({58, 0, 2}) - rec.at({0, 0, 2}));
  CHECK(travelled == doctest::Approx(1.2 * 58 / 20).epsilon(0.1));
}

TEST_CASE("m23-data project -> triangulate returns the joints; cameras JSON beside the output") {
  TempDir dir;
  const Tensor joints = skeleton_motion(40);
  save_npy(dir / "j.npy", joints);
  const CliRun p =
      m23_data("project " + quote(dir / "j.npy") + " --views 4 --seed 5 -o " + quote(dir / "p.npy"));
  REQUIRE(p.code == 0);
  CHECK(load_npy(dir / "p.npy").shape() == Shape{4, 40, 22, 2});
  REQUIRE(fs::exists(dir / "p.cameras.json"));
  const CliRun t = m23_data("triangulate " + quote(dir / "p.npy") + " --cameras " +
                            quote(dir / "p.cameras.json") + " -o " + quote(dir / "t.npy"));
  REQUIRE(t.code == 0);
  const Tensor back = load_npy(dir / "t.npy");
  REQUIRE(back.shape() == joints.shape());
  // Through float32 files and normalised coordinates: ~1e-6 relative to metres-sized coordinates.
  CHECK(m23::testing::max_abs_diff(back, joints) < 1e-4);
  // Another seed gives other cameras.
  REQUIRE(
      m23_data("project " + quote(dir / "j.npy") + " --views 4 --seed 6 -o " + quote(dir / "p6.npy")).code ==
      0);
  CHECK(m23::testing::max_abs_diff(load_npy(dir / "p6.npy"), load_npy(dir / "p.npy")) > 1e-3);
  // A cameras file for another number of views is refused.
  REQUIRE(
      m23_data("project " + quote(dir / "j.npy") + " --views 3 --seed 5 -o " + quote(dir / "p3.npy")).code ==
      0);
  plant(dir / "t3.npy");
  const CliRun bad = m23_data("triangulate " + quote(dir / "p.npy") + " --cameras " +
                              quote(dir / "p3.cameras.json") + " -o " + quote(dir / "t3.npy"));
  CHECK(bad.code == 1);
  CHECK(untouched(dir / "t3.npy"));
}

TEST_CASE("m23-data joints2bvh -> bvh2joints round trip, and resampling by --fps") {
  TempDir dir;
  const Tensor joints = skeleton_motion(45);
  save_npy(dir / "j.npy", joints);
  REQUIRE(m23_data("joints2bvh " + quote(dir / "j.npy") + " --fps 20 -o " + quote(dir / "m.bvh")).code == 0);
  const std::string bvh = slurp(dir / "m.bvh");
  CHECK(bvh.rfind("HIERARCHY", 0) == 0);
  CHECK(bvh.find("Frames: 45") != std::string::npos);
  CHECK(bvh.find("Frame Time: 0.05") != std::string::npos);
  REQUIRE(m23_data("bvh2joints " + quote(dir / "m.bvh") + " -o " + quote(dir / "b.npy")).code == 0);
  // bvh2joints gives HumanML3D's conventions (floor at 0, frame 0 at the origin facing +z).
  const Tensor expected = to_humanml3d_convention(joints);
  CHECK(m23::testing::max_abs_diff(expected, joints) > 0.1);  // the convention does change this clip
  CHECK(m23::testing::max_abs_diff(load_npy(dir / "b.npy"), expected) < 1e-4);
  // 45 frames at 20 fps (2.2 s) -> exactly 30 fps: 67 frames (t = 0, 1/30, ..., 2.2 s), the first
  // and last equal.
  REQUIRE(m23_data("bvh2joints " + quote(dir / "m.bvh") + " --fps 30 -o " + quote(dir / "b30.npy")).code ==
          0);
  const Tensor b30 = load_npy(dir / "b30.npy");
  CHECK(b30.size(0) == 67);
  CHECK(std::abs(b30.at({66, 0, 2}) - expected.at({44, 0, 2})) < 1e-4);

  // The rate travels with the file: bvh2joints writes it beside the .npy (b30.json), and the tools
  // that read joints take it from there: joints2bvh's frame time is 1/30 s, features resample from
  // 30 fps (67 frames -> 45 at exactly 20 fps -> 44 feature rows), render's GIF delay is 1/30 s; --fps 20 on
  // that file is refused rather than played 1.5x slow.
  CHECK(nlohmann::json::parse(slurp(dir / "b30.json")).at("fps") == 30);
  REQUIRE(m23_data("joints2bvh " + quote(dir / "b30.npy") + " -o " + quote(dir / "m30.bvh")).code == 0);
  CHECK(slurp(dir / "m30.bvh").find("Frame Time: 0.0333333333") != std::string::npos);
  REQUIRE(m23_data("features " + quote(dir / "b30.npy") + " -o " + quote(dir / "f30.npy")).code == 0);
  CHECK(load_npy(dir / "f30.npy").size(0) == 44);
  REQUIRE(m23_data("render " + quote(dir / "b30.npy") + " -o " + quote(dir / "b30.gif")).code == 0);
  const std::string gif = slurp(dir / "b30.gif");
  const size_t gce = gif.find("\x21\xf9\x04");  // the first graphic control extension: delay at +4
  REQUIRE(gce != std::string::npos);
  CHECK((uint8_t(gif[gce + 4]) | (uint8_t(gif[gce + 5]) << 8)) == 3);  // 1/30 s in 1/100 s
  plant(dir / "out.bvh");
  for (const std::string cmd : {"joints2bvh", "features", "render"}) {
    const CliRun r = m23_data(std::string(cmd) + " " + quote(dir / "b30.npy") + " --fps 20 -o " +
                              quote(dir / (cmd == std::string("render") ? "out.gif" : "out.bvh")));
    CAPTURE(cmd);
    CHECK(r.code == 1);
    CHECK(r.err.find("b30.npy is at 30 fps") != std::string::npos);
    CHECK(r.err.find("--fps says 20") != std::string::npos);
  }
  CHECK(untouched(dir / "out.bvh"));
  CHECK(!fs::exists(dir / "out.gif"));
  // Without a sidecar: --fps, else 20.
  REQUIRE(m23_data("joints2bvh " + quote(dir / "j.npy") + " -o " + quote(dir / "m20.bvh")).code == 0);
  CHECK(slurp(dir / "m20.bvh").find("Frame Time: 0.05") != std::string::npos);
}

TEST_CASE("m23-data render writes a GIF and a PNG") {
  TempDir dir;
  save_npy(dir / "j.npy", skeleton_motion(12));
  REQUIRE(m23_data("render " + quote(dir / "j.npy") + " --views 2 -o " + quote(dir / "m.gif")).code == 0);
  CHECK(slurp(dir / "m.gif").rfind("GIF89a", 0) == 0);
  REQUIRE(m23_data("render " + quote(dir / "j.npy") + " --frame 3 -o " + quote(dir / "m.png")).code == 0);
  CHECK(slurp(dir / "m.png").rfind("\x89PNG", 0) == 0);
}

TEST_CASE("m23-data: bad input gives exit code 1, one line naming the file, and overwrites nothing") {
  TempDir dir;
  plant(dir / "out.npy");
  auto expect_refused = [&](const std::string& cls, const std::string& args, const std::string& needle) {
    const CliRun r = m23_data(args);
    m23::testing::record_refusal(cls, M23_DATA_EXE, args, r.err, dir.path());
    INFO("args: ", args, "\nstderr: ", r.err);
    CHECK(r.code == 1);
    CHECK(r.err.find(needle) != std::string::npos);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK(untouched(dir / "out.npy"));
  };
  // A missing file.
  expect_refused("a missing file", "features " + quote(dir / "missing.npy") + " -o " + quote(dir / "out.npy"),
                 "missing.npy");
  // A wrong shape.
  save_npy(dir / "wrong.npy", Tensor::zeros({10, 21, 3}));
  expect_refused("a wrong shape", "features " + quote(dir / "wrong.npy") + " -o " + quote(dir / "out.npy"),
                 "wrong.npy");
  // NaN.
  Tensor nan = skeleton_motion(10);
  nan.set({4, 7, 1}, std::numeric_limits<float>::quiet_NaN());
  save_npy(dir / "nan.npy", nan);
  expect_refused("NaN in the joints", "features " + quote(dir / "nan.npy") + " -o " + quote(dir / "out.npy"),
                 "nan.npy");
  expect_refused("NaN in the joints",
                 "joints2bvh " + quote(dir / "nan.npy") + " -o " + quote(dir / "out.npy"), "nan.npy");
  // A truncated .npy.
  save_npy(dir / "whole.npy", skeleton_motion(10));
  const std::string bytes = slurp(dir / "whole.npy");
  std::ofstream(dir / "cut.npy", std::ios::binary) << bytes.substr(0, bytes.size() - 100);
  expect_refused("a truncated .npy", "recover " + quote(dir / "cut.npy") + " -o " + quote(dir / "out.npy"),
                 "cut.npy");
  // A malformed BVH names the file and the line.
  std::ofstream(dir / "bad.bvh") << "HIERARCHY\nROOT hips\n{\n  OFFSET 0 zero 0\n";
  expect_refused("a malformed BVH", "bvh2joints " + quote(dir / "bad.bvh") + " -o " + quote(dir / "out.npy"),
                 "bad.bvh:4");
  // Cameras JSON that is not JSON.
  save_npy(dir / "p.npy", Tensor::zeros({2, 5, 22, 2}));
  std::ofstream(dir / "cams.json") << "{ not json";
  expect_refused("cameras JSON that is not JSON",
                 "triangulate " + quote(dir / "p.npy") + " --cameras " + quote(dir / "cams.json") + " -o " +
                     quote(dir / "out.npy"),
                 "cams.json");
  // A bad option value of an importer: the library names its option, the tool the flag.
  expect_refused("a bad option value",
                 "import-penn " + quote(dir / "penn") + " --sides bogus -o " + quote(dir / "out.npy"),
                 "import-penn: --sides: must be auto, stored or swap, not 'bogus'");
  // An option out of range.
  save_npy(dir / "j.npy", skeleton_motion(10));
  const CliRun r = m23_data("project " + quote(dir / "j.npy") + " --views 0 -o " + quote(dir / "out.npy"));
  CHECK(r.code != 0);
  CHECK(untouched(dir / "out.npy"));
  // Numbers that are not finite, which CLI11's range checks let through: refused by name, nothing
  // written (before: --elevation nan wrote a blank GIF with exit code 0, --fps nan was ignored).
  save_npy(dir / "walk.npy", skeleton_motion(10));
  write_text_atomic(dir / "walk.bvh", geometry::format_bvh(geometry::smpl22_to_bvh(skeleton_motion(10))),
                    "test");
  for (const std::string& args :
       {"render " + quote(dir / "walk.npy") + " --elevation nan -o " + quote(dir / "out.gif"),
        "render " + quote(dir / "walk.npy") + " --azimuth inf -o " + quote(dir / "out.gif"),
        "render " + quote(dir / "walk.npy") + " --fps 1e999 -o " + quote(dir / "out.gif"),
        "bvh2joints " + quote(dir / "walk.bvh") + " --fps nan -o " + quote(dir / "out.npy"),
        "bvh2joints " + quote(dir / "walk.bvh") + " --metres-per-unit nan -o " + quote(dir / "out.npy"),
        "joints2bvh " + quote(dir / "walk.npy") + " --fps -inf -o " + quote(dir / "out.npy")}) {
    const CliRun f = m23_data(args);
    m23::testing::record_refusal("a number that is not finite", M23_DATA_EXE, args, f.err, dir.path());
    INFO("args: ", args, "\nstderr: ", f.err);
    CHECK(f.code != 0);
    CHECK(f.err.find("must be a finite number") != std::string::npos);
    CHECK(untouched(dir / "out.npy"));
  }
  // A value no joint has in a BVH, and all-zero joints: refused, not NaN or an empty picture.
  {
    std::string text = slurp(dir / "walk.bvh");
    const size_t last = text.rfind('\n', text.size() - 2);
    text = text.substr(0, last + 1) + "1e308" + text.substr(text.find(' ', last + 1));
    write_text_atomic(dir / "huge.bvh", text, "test");
  }
  expect_refused("a BVH value no body has (1e308)",
                 "bvh2joints " + quote(dir / "huge.bvh") + " -o " + quote(dir / "out.npy"),
                 "value 0 is 1e308, beyond");
  save_npy(dir / "zeros.npy", Tensor::zeros({10, 22, 3}));
  expect_refused("all-zero joints", "render " + quote(dir / "zeros.npy") + " -o " + quote(dir / "out.gif"),
                 "every joint of every frame is at the same point");
  expect_refused("all-zero joints",
                 "joints2bvh " + quote(dir / "zeros.npy") + " -o " + quote(dir / "out.npy"),
                 "every bone is 0 m long");
  // An endless input and a render that would need gigabytes: refused with the reason.
  expect_refused("an endless input (/dev/zero)", "bvh2joints /dev/zero -o " + quote(dir / "out.npy"),
                 "more than 1024 MiB");
  expect_refused(
      "a render that would need gigabytes",
      "render " + quote(dir / "walk.npy") + " --size 4096 4096 --views 16 -o " + quote(dir / "out.gif"),
      "more than the 1024 MiB a render may use");
  CHECK(!fs::exists(dir / "out.gif"));
}

TEST_CASE("m23-data amc2joints on the HDM05 sample") {
  const fs::path hdm = m23::testing::shared_data("hdm05_sample");
  if (hdm.empty()) return;
  TempDir dir;
  fs::path amc;
  for (const auto& e : fs::directory_iterator(hdm))
    if (e.path().extension() == ".amc") amc = e.path();
  REQUIRE(!amc.empty());
  const CliRun r = m23_data("amc2joints " + quote(hdm / "HDM_bd.asf") + " " + quote(amc) + " --fps 20 -o " +
                            quote(dir / "a.npy"));
  REQUIRE(r.code == 0);
  const Tensor j = load_npy(dir / "a.npy");
  CHECK(j.size(1) == 22);
  CHECK(j.size(0) > 20);
}
