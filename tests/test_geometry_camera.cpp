// Cameras (SPEC §2), projection, world noise, the 2D local motion with next root and its
// normalisation (SPEC §1), the camera embedding and the cameras JSON file.
#include <doctest/doctest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "geometry/camera.h"
#include "geometry/local_motion.h"
#include "geometry/projection.h"
#include "tensor/rng.h"
#include "tests/test_geometry_cameras_util.h"

using namespace m23;
using namespace m23::geometry;
using m23::testing::max_abs_diff;
using m23::testing::synthetic_joints;
namespace fs = std::filesystem;

namespace {
constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
}  // namespace

TEST_CASE("camera pose: the formula of SPEC §2, looking at its target") {
  const Camera c0(0.0, 0.0, 4.5);
  CHECK((c0.position() - Eigen::Vector3d(0, 0, -4.5)).norm() < 1e-12);
  CHECK((c0.to_camera(Eigen::Vector3d::Zero()) - Eigen::Vector3d(0, 0, 4.5)).norm() < 1e-12);
  // Image y points down: a point above the target has a smaller v.
  CHECK(c0.project(Eigen::Vector3d(0, 1, 0), Projection::Orthographic).y() < kPrincipal);
  for (int i = 0; i < 20; ++i) {
    const double h = 0.37 * i - 2.0, e = (i % 7 - 3) * 10 * kDeg, d = 1.0 + 0.3 * i;
    const Eigen::Vector3d target(0.1 * i, -0.2, 0.05 * i * i);
    const Camera c(h, e, d, target);
    // Independent construction of R_y(h) R_x(e) R_z(pi) with Eigen's angle-axis rotations.
    const Eigen::Matrix3d r =
        (Eigen::AngleAxisd(h, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(e, Eigen::Vector3d::UnitX()) *
         Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitZ()))
            .toRotationMatrix();
    CHECK((c.rotation_c2w() - r).norm() < 1e-12);
    const Eigen::Vector3d pos =
        target + d * Eigen::Vector3d(-std::sin(h) * std::cos(e), std::sin(e), -std::cos(h) * std::cos(e));
    CHECK((c.position() - pos).norm() < 1e-12);
    CHECK((c.to_camera(target) - Eigen::Vector3d(0, 0, d)).norm() < 1e-12);  // on the optical axis
    CHECK((c.world_to_camera() * c.camera_to_world() - Eigen::Matrix4d::Identity()).norm() < 1e-12);
    for (Projection p : {Projection::Orthographic, Projection::Perspective})
      CHECK((c.project(target, p) - Eigen::Vector2d(kPrincipal, kPrincipal)).norm() < 1e-9);
  }
  CHECK(std::abs(kFocal - 224.0 * std::sqrt(2.0)) < 1e-12);
  CHECK_ERROR(Camera(0, 0, 0.0), "distance");
  CHECK_ERROR(Camera(0, kPi / 2, 1.0), "elevation");
  CHECK_ERROR(Camera(NAN, 0, 1.0), "not finite");
  CHECK_ERROR(Camera(0, 0, 1.0).project(Eigen::Vector3d(0, 0, -5), Projection::Perspective), "not in front");
}

TEST_CASE("camera sampling: uniform multi-view ring and the 2D-pretraining camera, deterministic") {
  Generator g1(7), g2(7), g3(8);
  const auto a = sample_multiview_cameras(g1), b = sample_multiview_cameras(g2),
             c = sample_multiview_cameras(g3);
  REQUIRE(a.size() == 4);
  CHECK(a[0].azimuth() == b[0].azimuth());
  CHECK(a[0].azimuth() != c[0].azimuth());
  CHECK(a[0].azimuth() >= 0);
  CHECK(a[0].azimuth() < 2 * kPi);
  for (size_t i = 0; i < 4; ++i) {
    CHECK(std::abs(a[i].azimuth() - a[0].azimuth() - i * kPi / 2) < 1e-12);
    CHECK(std::abs(a[i].elevation() - 5 * kDeg) < 1e-12);
    CHECK(a[i].distance() == 4.5);
  }
  CameraSampling eight;
  eight.views = 8;
  const auto e8 = sample_multiview_cameras(g1, eight);
  CHECK(std::abs(e8[1].azimuth() - e8[0].azimuth() - kPi / 4) < 1e-12);
  // A narrower fan (m23-sample --view-step): the same first azimuth from the same draw, then the step.
  CameraSampling fan;
  fan.azimuth_step_deg = 20;
  Generator g4(7);
  const auto f = sample_multiview_cameras(g4, fan);
  REQUIRE(f.size() == 4);
  CHECK(f[0].azimuth() == a[0].azimuth());
  for (size_t i = 0; i < 4; ++i) CHECK(std::abs(f[i].azimuth() - f[0].azimuth() - i * 20 * kDeg) < 1e-12);
  fan.azimuth_step_deg = 90;  // the ring's step given explicitly: the same cameras to rounding
  Generator g5(7);
  const auto r = sample_multiview_cameras(g5, fan);
  for (size_t i = 0; i < 4; ++i) CHECK(std::abs(r[i].azimuth() - a[i].azimuth()) < 1e-12);
  for (const double bad : {-1.0, 361.0, double(NAN)}) {
    fan.azimuth_step_deg = bad;
    CHECK_ERROR(sample_multiview_cameras(g5, fan), "azimuth step");
  }
  double lo = 1, hi = -1, az_hi = 0;
  Generator g(3);
  for (int i = 0; i < 400; ++i) {
    const Camera p = sample_pretrain_camera(g);
    lo = std::min(lo, p.elevation()), hi = std::max(hi, p.elevation()), az_hi = std::max(az_hi, p.azimuth());
  }
  CHECK(lo >= -30 * kDeg);
  CHECK(hi <= 30 * kDeg);
  CHECK(lo < -25 * kDeg);
  CHECK(hi > 25 * kDeg);
  CHECK(az_hi > 5.5);
}

TEST_CASE("camera embedding: [dtheta, sin dphi, cos dphi, dr, 1] relative to view 0") {
  Generator g(11);
  const auto cams = sample_multiview_cameras(g);
  const Tensor e = camera_embedding(cams);
  REQUIRE(e.shape() == Shape{4, 5});
  for (int64_t i = 0; i < 4; ++i) {
    // Azimuth h moves the camera to (-sin h, ., -cos h): phi = atan2(z, x) turns by -h, so
    // dphi = -i 90 degrees (mod 360).
    const double dphi = std::fmod(-i * kPi / 2 + 4 * kPi, 2 * kPi);
    CHECK(e.at({i, 0}) == doctest::Approx(0).epsilon(1e-6));
    CHECK(e.at({i, 1}) == doctest::Approx(std::sin(dphi)).epsilon(1e-6));
    CHECK(e.at({i, 2}) == doctest::Approx(std::cos(dphi)).epsilon(1e-6));
    CHECK(e.at({i, 3}) == doctest::Approx(0).epsilon(1e-6));
    CHECK(e.at({i, 4}) == 1.0f);
  }
  // theta is measured from +y: raising the camera by de lowers theta by de; distance differences.
  const Tensor e2 =
      camera_embedding({Camera(0.3, 5 * kDeg, 4.5), Camera(0.3, 20 * kDeg, 6.0, Eigen::Vector3d(1, 2, 3))});
  CHECK(e2.at({1, 0}) == doctest::Approx(-15 * kDeg).epsilon(1e-6));
  CHECK(e2.at({1, 3}) == doctest::Approx(1.5).epsilon(1e-6));
  CHECK(e2.at({1, 2}) == doctest::Approx(1.0).epsilon(1e-6));
  CHECK(camera_embedding(cams, 2.5f).at({3, 4}) == 2.5f);
  CHECK_ERROR(camera_embedding({}), "no cameras");
}

TEST_CASE("cameras JSON: round trip and malformed files") {
  Generator g(5);
  CameraSet set;
  set.projection = Projection::Perspective;
  set.cameras = sample_multiview_cameras(g);
  set.cameras.push_back(Camera(0.5, -0.2, 3.0, Eigen::Vector3d(1, 2, 3), Intrinsics{500, 100, 90}));
  set.representation = "local_motion";
  set.kp_box_size = 123.25;
  set.origin = Eigen::Vector3d(0.5, 0.9, -1);
  const fs::path dir = fs::temp_directory_path() / ("m23_test_geocam_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path file = dir / "cams.json";
  save_cameras(file, set);
  const CameraSet back = load_cameras(file);
  CHECK(back.projection == Projection::Perspective);
  CHECK(back.representation == "local_motion");
  CHECK(back.kp_box_size == 123.25);
  CHECK((back.origin - set.origin).norm() == 0);
  REQUIRE(back.size() == 5);
  for (size_t i = 0; i < 5; ++i) {
    CHECK((back.cameras[i].position() - set.cameras[i].position()).norm() < 1e-12);
    CHECK((back.cameras[i].rotation_c2w() - set.cameras[i].rotation_c2w()).norm() < 1e-12);
    CHECK(back.cameras[i].intrinsics().focal == set.cameras[i].intrinsics().focal);
    CHECK(back.cameras[i].intrinsics().cy == set.cameras[i].intrinsics().cy);
  }
  const std::string ok = R"({"format": "m23-cameras", "version": 1, "projection": "orthographic",
                             "cameras": [{"azimuth_deg": 10, "elevation_deg": 5, "distance": 4.5}]})";
  CHECK(cameras_from_json(ok, "ok.json").size() == 1);
  auto bad = [](std::string from, const std::string& to) {
    return from.replace(from.find(to.substr(0, to.find('|'))), to.find('|'), to.substr(to.find('|') + 1));
  };
  CHECK_ERROR(cameras_from_json("{not json", "x.json"), "x.json: parse");
  CHECK_ERROR(cameras_from_json("[1, 2]", "x.json"), "not a JSON object");
  CHECK_ERROR(cameras_from_json(bad(ok, "m23-cameras|other"), "x.json"), "format");
  CHECK_ERROR(cameras_from_json(bad(ok, "\"version\": 1|\"version\": 2"), "x.json"), "unsupported version 2");
  CHECK_ERROR(cameras_from_json(bad(ok, "orthographic|fisheye"), "x.json"), "unknown projection 'fisheye'");
  CHECK_ERROR(cameras_from_json(bad(ok, "\"distance\": 4.5|\"distance\": -1"), "x.json"),
              "cameras[0]: Camera: distance");
  CHECK_ERROR(cameras_from_json(bad(ok, "\"distance\": 4.5|\"distance\": \"far\""), "x.json"),
              "cameras[0].distance: expected a number");
  CHECK_ERROR(cameras_from_json(bad(ok, ", \"distance\": 4.5|"), "x.json"),
              "cameras[0]: missing field 'distance'");
  CHECK_ERROR(
      cameras_from_json(bad(ok, "\"azimuth_deg\": 10|\"azimuth_deg\": 10, \"target\": [1, 2]"), "x.json"),
      "cameras[0].target: expected [x, y, z]");
  CHECK_ERROR(cameras_from_json(
                  R"({"format": "m23-cameras", "version": 1, "projection": "orthographic", "cameras": []})",
                  "x.json"),
              "non-empty array");
  CHECK_ERROR(load_cameras(dir / "missing.json"), "missing.json: cannot open");
  fs::remove_all(dir);
}

TEST_CASE("projection: orthographic and perspective against the camera's own formula; world noise") {
  Generator g(2);
  const auto cams = sample_multiview_cameras(g);
  const Tensor pts = synthetic_joints(5);  // (5, 22, 3)
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    const Tensor kp = project_points(pts, root_following(cams), p);
    REQUIRE(kp.shape() == Shape{4, 5, 22, 2});
    for (int64_t v = 0; v < 4; ++v)
      for (int64_t t = 0; t < 5; t += 2)
        for (int64_t j = 0; j < 22; j += 7) {
          const Eigen::Vector3d x(pts.at({t, j, 0}), pts.at({t, j, 1}), pts.at({t, j, 2}));
          const Eigen::Vector3d xc = cams[size_t(v)].to_camera(x);
          const double z = p == Projection::Orthographic ? 1.0 : xc.z();
          CHECK(kp.at({v, t, j, 0}) == doctest::Approx(kFocal * xc.x() / z + kPrincipal).epsilon(1e-6));
          CHECK(kp.at({v, t, j, 1}) == doctest::Approx(kFocal * xc.y() / z + kPrincipal).epsilon(1e-6));
        }
  }
  const Tensor cc = to_camera_coords(pts, cams);
  CHECK(cc.shape() == Shape{4, 5, 22, 3});
  CHECK(cc.at({1, 2, 3, 2}) ==
        doctest::Approx(
            cams[1].to_camera(Eigen::Vector3d(pts.at({2, 3, 0}), pts.at({2, 3, 1}), pts.at({2, 3, 2}))).z()));
  // World noise: x, y of R_w2c n = the camera coordinates of (target + n) minus those of the target.
  const Tensor n = randn({300, 3}, g);
  const Tensor vn = project_world_noise(n, cams);
  REQUIRE(vn.shape() == Shape{4, 300, 2});
  const Tensor shifted = to_camera_coords(n, cams);  // targets are the origin
  double var = 0;
  for (int64_t v = 0; v < 4; ++v)
    for (int64_t i = 0; i < 300; ++i) {
      CHECK(vn.at({v, i, 0}) == doctest::Approx(shifted.at({v, i, 0})).epsilon(1e-5));
      CHECK(vn.at({v, i, 1}) == doctest::Approx(shifted.at({v, i, 1})).epsilon(1e-5));
      var += vn.at({v, i, 0}) * vn.at({v, i, 0}) / 1200.0;
    }
  CHECK(var == doctest::Approx(1.0).epsilon(0.15));  // a rotation keeps N(0, I)
  Tensor bad = pts.clone();
  bad.set({1, 2, 0}, NAN);
  CHECK_ERROR(project_points(bad, cams, Projection::Orthographic), "point 24 coordinate 0 is not finite");
  CHECK_ERROR(project_points(Tensor::zeros({4, 2}), cams, Projection::Orthographic), "(..., 3)");
  CHECK_ERROR(project_points(Tensor::from_vector({1, 3}, {0.0f, 0.0f, -5.0f}), {Camera(0, 0, 1.0)},
                             Projection::Perspective),
              "behind");
}

TEST_CASE("local motion with next root: 3D layout, root-following projection, normalize_kp_2d") {
  const Tensor j = synthetic_joints(40);
  const Tensor l = local_motion_3d(j);
  REQUIRE(l.shape() == Shape{40, 23, 3});
  for (int64_t t : {0, 17, 39})
    for (int k = 0; k < 3; ++k) {
      CHECK(l.at({t, 0, k}) == 0.0f);
      CHECK(l.at({t, 5, k}) == doctest::Approx(j.at({t, 5, k}) - j.at({t, 0, k})));
      const int64_t nt = std::min<int64_t>(t + 1, 39);
      CHECK(l.at({t, 22, k}) == doctest::Approx(j.at({nt, 0, k}) - j.at({t, 0, k})));
    }
  CHECK(l.at({39, 22, 0}) == 0.0f);  // last frame: next root repeated
  CHECK_ERROR(local_motion_3d(Tensor::zeros({4, 21, 3})), "(F >= 1, 22, 3)");

  Generator g(9);
  const auto cams = sample_multiview_cameras(g);
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    const Tensor kp = project_points(l, root_following(cams), p);  // (4, 40, 23, 2)
    for (int64_t v = 0; v < 4; ++v)
      CHECK(kp.at({v, 11, 0, 0}) == doctest::Approx(kPrincipal));  // root at the centre
    const NormalizedKeypoints n = normalize_kp_2d(kp, 2);
    double size = 0;  // independent: 1.2 * max over frames of 2 max |delta| in view 2
    for (int64_t t = 0; t < 40; ++t)
      for (int64_t q = 0; q < 23; ++q)
        for (int k = 0; k < 2; ++k)
          size = std::max(size, 2.0 * std::abs(kp.at({2, t, q, k}) - kp.at({2, t, 0, k})));
    CHECK(n.box_size == doctest::Approx(1.2 * size).epsilon(1e-9));
    double mx_ref = 0, mx_all = 0;
    for (float x : n.kp.slice(0, 2, 3).to_vector()) mx_ref = std::max(mx_ref, double(std::abs(x)));
    for (float x : n.kp.to_vector()) mx_all = std::max(mx_all, double(std::abs(x)));
    CHECK(mx_ref == doctest::Approx(1.0 / 1.2).epsilon(1e-6));  // about [-0.83, 0.83]
    CHECK(mx_all < 1.2);
    CHECK(max_abs_diff(denormalize_kp_2d(n.kp, n.box_size), kp) < 1e-4);

    const LocalMotion2D lm = local_motion_2d(j, cams, p, 2);
    REQUIRE(lm.x.shape() == Shape{4, 40, 22, 2});
    CHECK(lm.box_size == n.box_size);
    CHECK(max_abs_diff(lm.x, n.kp.slice(2, 1, 23).contiguous()) == 0);
  }
  // The 2D pretraining sample: one camera with a random elevation, the same 44 channels.
  const Camera pre = sample_pretrain_camera(g);
  const LocalMotion2D one = local_motion_2d(j, {pre}, Projection::Orthographic, g);
  CHECK(one.x.shape() == Shape{1, 40, 22, 2});
  CHECK(one.ref_view == 0);
  double mx1 = 0;
  for (float x : one.x.to_vector()) mx1 = std::max(mx1, double(std::abs(x)));
  CHECK(mx1 == doctest::Approx(1.0 / 1.2).epsilon(1e-6));
  Generator ga(1), gb(1);
  CHECK(local_motion_2d(j, cams, Projection::Orthographic, ga).ref_view ==
        local_motion_2d(j, cams, Projection::Orthographic, gb).ref_view);
  CHECK_ERROR(normalize_kp_2d(Tensor::full({2, 3, 4, 2}, 112.0f), 0), "box has size 0");
  CHECK_ERROR(normalize_kp_2d(Tensor::zeros({2, 3, 4, 2}), 5), "reference view 5 out of range");
}
