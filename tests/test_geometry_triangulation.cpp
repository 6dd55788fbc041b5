// Triangulation (orthographic least squares, perspective DLT), confidence weights, degenerate
// inputs, recovery of joints from the 2D local motion (SPEC §5), height normalisation, and the
// MAS consistency block (triangulate then re-project).
//
// Eigen's JacobiSVD of an 8x4 matrix, inlined with GCC 12's AVX-512 intrinsics, trips
// -Wmaybe-uninitialized (GCC PR 105593; see tensor/kernels/gemm_reference.cpp).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <doctest/doctest.h>

#include <array>

#include <Eigen/SVD>
#include <filesystem>

#include "geometry/camera.h"
#include "geometry/local_motion.h"
#include "geometry/projection.h"
#include "geometry/triangulation.h"
#include "tensor/io_npy.h"
#include "tensor/rng.h"
#include "tensor/threads.h"
#include "tests/skip.h"
#include "tests/test_geometry_cameras_util.h"

using namespace m23;
using namespace m23::geometry;
using m23::testing::max_abs_diff;
using m23::testing::synthetic_joints;

namespace {

// n random points in a 2 m box around `centre` (so perspective cameras at 4.5 m see them all).
Tensor random_points(int64_t n, Generator& g, float centre_y = 0.0f) {
  Tensor p = uniform({n, 3}, -1.0f, 1.0f, g);
  for (int64_t i = 0; i < n; ++i) p.set({i, 1}, p.at({i, 1}) + centre_y);
  return p;
}

Tensor add_noise(const Tensor& kp, float sigma, Generator& g) {
  return (kp.clone().add_(randn(kp.shape(), g), sigma));
}

double rms_error(const Tensor& a, const Tensor& b) {
  const std::vector<float> x = a.to_vector(), y = b.to_vector();
  double s = 0;
  for (size_t i = 0; i < x.size(); i += 3) {
    double d = 0;
    for (int k = 0; k < 3; ++k) d += (double(x[i + k]) - y[i + k]) * (double(x[i + k]) - y[i + k]);
    s += d;
  }
  return std::sqrt(s / double(x.size() / 3));
}

}  // namespace

TEST_CASE("triangulate: project then triangulate returns the points (V = 2, 3, 4, 8)") {
  Generator g(21);
  const Tensor pts = random_points(500, g);
  for (Projection p : {Projection::Orthographic, Projection::Perspective})
    for (int v : {2, 3, 4, 8}) {
      CameraSampling opt;
      opt.views = v;
      opt.elevation_deg = 15;
      auto cams = sample_multiview_cameras(g, opt);
      if (v == 2)
        cams[1] = Camera(cams[0].azimuth() + 1.0, -0.3, 5.0);  // not opposite: a non-degenerate pair
      const Tensor kp = project_points(pts, cams, p);
      const Tensor back = triangulate(kp, cams, p);
      INFO(std::string(projection_name(p)), " V=", v);
      REQUIRE(back.shape() == Shape{500, 3});
      CHECK(max_abs_diff(back, pts) < 1e-5);
      CHECK(max_abs_diff(triangulate_reproject(kp, cams, p), kp) < 2e-3);  // pixels
    }
}

TEST_CASE("triangulate: the error grows in proportion to the 2D noise") {
  Generator g(4);
  const auto cams = sample_multiview_cameras(g);
  const Tensor pts = random_points(4000, g);
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    const Tensor kp = project_points(pts, cams, p);
    std::vector<double> err;
    for (float sigma : {0.25f, 0.5f, 1.0f, 2.0f, 4.0f})
      err.push_back(rms_error(triangulate(add_noise(kp, sigma, g), cams, p), pts));
    INFO(std::string(projection_name(p)), " errors ", err[0], " ", err[1], " ", err[2], " ", err[3], " ",
         err[4]);
    for (size_t i = 1; i < err.size(); ++i) CHECK(err[i] / err[i - 1] == doctest::Approx(2.0).epsilon(0.15));
    // Orthographic, 4 views 90 degrees apart at elevation e: the normal matrix of the 8 rows is
    // diag(2 + 2 sin^2 e, 4 cos^2 e, 2 + 2 sin^2 e), so the per-point RMS error is
    // sigma / f * sqrt(trace of its inverse) = 1.1155 sigma / f at e = 5 degrees.
    if (p == Projection::Orthographic) {
      const double s2 = std::pow(std::sin(5.0 * 3.141592653589793 / 180.0), 2);
      const double expect = std::sqrt(2.0 / (2.0 + 2.0 * s2) + 1.0 / (4.0 * (1.0 - s2))) / kFocal;
      CHECK(err[2] == doctest::Approx(expect).epsilon(0.05));
    }
  }
}

TEST_CASE("triangulate: perspective DLT equals the SVD solution on noisy rays") {
  Generator g(8);
  auto cams = sample_multiview_cameras(g);
  const Tensor pts = random_points(200, g);
  const Tensor kp = add_noise(project_points(pts, cams, Projection::Perspective), 3.0f, g);
  const Tensor got = triangulate(kp, cams, Projection::Perspective);
  for (int64_t i = 0; i < 200; ++i) {
    Eigen::Matrix<double, 8, 4> a;
    for (int64_t v = 0; v < 4; ++v) {
      Eigen::Matrix<double, 3, 4> pm = cams[size_t(v)].world_to_camera().topRows<3>();
      const double xn = (kp.at({v, i, 0}) - kPrincipal) / kFocal,
                   yn = (kp.at({v, i, 1}) - kPrincipal) / kFocal;
      a.row(2 * v) = xn * pm.row(2) - pm.row(0);
      a.row(2 * v + 1) = yn * pm.row(2) - pm.row(1);
    }
    const Eigen::Vector4d h =
        Eigen::JacobiSVD<Eigen::Matrix<double, 8, 4>>(a, Eigen::ComputeFullV).matrixV().col(3);
    for (int k = 0; k < 3; ++k) CHECK(got.at({i, k}) == doctest::Approx(h[k] / h[3]).epsilon(1e-6));
  }
}

TEST_CASE("triangulate: confidence weights ignore a corrupted low-confidence view") {
  Generator g(6);
  const auto cams = sample_multiview_cameras(g);
  const Tensor pts = random_points(300, g);
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    Tensor kp = project_points(pts, cams, p);
    Tensor w = Tensor::ones({4, 300});
    for (int64_t i = 0; i < 300; ++i) {
      kp.set({2, i, 0}, kp.at({2, i, 0}) + 40.0f);  // view 2 is off by 40 pixels
      kp.set({2, i, 1}, kp.at({2, i, 1}) - 25.0f);
      w.set({2, i}, 1e-4f);
    }
    INFO(std::string(projection_name(p)));
    CHECK(max_abs_diff(triangulate(kp, cams, p), pts) > 0.03);     // unweighted: pulled away
    CHECK(max_abs_diff(triangulate(kp, cams, p, w), pts) < 2e-5);  // weighted: view 2 ignored
    Tensor kp_nan = kp.clone();
    for (int64_t i = 0; i < 300; ++i) w.set({2, i}, 0.0f), kp_nan.set({2, i, 0}, NAN);
    CHECK(max_abs_diff(triangulate(kp_nan, cams, p, w), pts) < 1e-5);  // weight 0: even NaN is fine
    // The weighted result of uniform weights equals the unweighted one.
    CHECK(max_abs_diff(triangulate(kp, cams, p, Tensor::full({4, 300}, 2.0f)), triangulate(kp, cams, p)) <
          1e-6);
  }
}

TEST_CASE("triangulate: degenerate inputs are clear errors") {
  Generator g(3);
  const auto cams = sample_multiview_cameras(g);
  const Tensor pts = random_points(10, g);
  const Tensor kp = project_points(pts, cams, Projection::Orthographic);
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    CHECK_ERROR(triangulate(kp.slice(0, 0, 1), {cams[0]}, p), "1 view(s): at least 2");
    CHECK_ERROR(triangulate(kp, {cams[0], cams[1]}, p), "4 views but there are 2 cameras");
    const std::vector<Camera> same(4, cams[1]);
    CHECK_ERROR(triangulate(kp, same, p),
                p == Projection::Orthographic ? "parallel directions" : "share one centre");
    Tensor bad = kp.clone();
    bad.set({3, 7, 1}, NAN);
    CHECK_ERROR(triangulate(bad, cams, p), "view 3 point 7 is not finite");
    Tensor w = Tensor::zeros({4, 10});
    for (int64_t i = 0; i < 10; ++i) w.set({0, i}, 1.0f);
    CHECK_ERROR(triangulate(kp, cams, p, w), "point 0: fewer than 2 views with weight > 0");
    CHECK_ERROR(triangulate(kp, cams, p, Tensor::ones({4, 9})), "weights must be (4, 10)");
    CHECK_ERROR(triangulate(kp, cams, p, Tensor::full({4, 10}, -1.0f)), "must be finite and >= 0");
  }
  // Two orthographic cameras opposite each other see the same rows: depth is undetermined.
  CHECK_ERROR(triangulate(kp.slice(0, 0, 2), {Camera(0.2, 0, 4.5), Camera(0.2 + 3.141592653589793, 0, 4.5)},
                          Projection::Orthographic),
              "parallel directions");
}

TEST_CASE("triangulate: the same result on 1 and 2 threads") {
  Generator g(12);
  const auto cams = sample_multiview_cameras(g);
  const Tensor kp = add_noise(project_points(random_points(6600, g), cams, Projection::Perspective), 1.0f, g);
  const int saved = num_threads();
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    set_num_threads(1);
    const Tensor a = triangulate(kp, cams, p);
    set_num_threads(2);
    const Tensor b = triangulate(kp, cams, p);
    CHECK(a.to_vector() == b.to_vector());
  }
  set_num_threads(saved);
}

TEST_CASE("global motion from next-root offsets, and height normalisation, by hand") {
  Tensor local = Tensor::zeros({3, 23, 3});
  // Next-root offsets (1, 0, 0), (0, 0, 2), (5, 5, 5): root[1] = root[0] + (1, 0, 0), root[2] = + (1, 0, 2).
  local.set({0, 22, 0}, 1.0f);
  local.set({1, 22, 2}, 2.0f);
  for (int k = 0; k < 3; ++k) local.set({2, 22, k}, 5.0f);
  local.set({2, 4, 1}, 0.5f);  // joint 4 of frame 2, 0.5 above the root
  const Tensor g = local_to_global(local, Eigen::Vector3d(10, 0, 0));
  REQUIRE(g.shape() == Shape{3, 22, 3});
  CHECK(g.at({0, 0, 0}) == 10.0f);
  CHECK(g.at({1, 0, 0}) == 11.0f);
  CHECK(g.at({2, 0, 0}) == 11.0f);
  CHECK(g.at({2, 0, 2}) == 2.0f);
  CHECK(g.at({2, 4, 1}) == 0.5f);
  CHECK(g.at({2, 4, 2}) == 2.0f);

  // A straight skeleton: every leg bone 0.2 m, every spine bone 0.1 m -> height 0.8 + 0.5 = 1.3.
  Tensor pts = Tensor::zeros({2, 23, 3});
  const int left[] = {0, 1, 4, 7, 10}, right[] = {0, 2, 5, 8, 11}, spine[] = {0, 3, 6, 9, 12, 15};
  for (int t = 0; t < 2; ++t) {
    const float s = t == 0 ? 1.0f : 0.001f;  // frame 1 is tiny: its scale is clamped to 5
    for (int k = 1; k < 5; ++k)
      pts.set({t, left[k], 1}, -0.2f * k * s), pts.set({t, right[k], 1}, -0.2f * k * s);
    for (int k = 1; k < 6; ++k) pts.set({t, spine[k], 1}, 0.1f * k * s);
    pts.set({t, 22, 0}, 0.3f);
  }
  const HeightNormalized h = height_normalize(pts);
  CHECK(h.scale.at({0}) == doctest::Approx(1.6787 / 1.3).epsilon(1e-6));
  CHECK(h.scale.at({1}) == 5.0f);
  CHECK(h.points.at({0, 22, 0}) == doctest::Approx(0.3 * 1.6787 / 1.3).epsilon(1e-6));
  CHECK_ERROR(height_normalize(Tensor::zeros({2, 10, 3})), "(F, P >= 16, 3)");
}

TEST_CASE("recover_joints: the 2D local motion of 4 views gives the joints back") {
  const Tensor j = synthetic_joints(300);
  Generator g(17);
  for (int v : {3, 4, 8}) {  // V = 2 opposite views are near-degenerate for perspective
    CameraSampling opt;
    opt.views = v;
    const auto cams = sample_multiview_cameras(g, opt);
    for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
      const LocalMotion2D lm = local_motion_2d(j, cams, p, g);
      RecoverOptions ro;
      ro.box_size = lm.box_size;
      ro.origin = Eigen::Vector3d(j.at({0, 0, 0}), j.at({0, 0, 1}), j.at({0, 0, 2}));
      INFO(std::string(projection_name(p)), " V=", v);
      CHECK(max_abs_diff(recover_joints(lm.x, cams, p, ro), j) < 1e-5);
      // The clean local motion is already consistent.
      CHECK(max_abs_diff(consistent_local_motion(lm.x, cams, p, lm.box_size), lm.x) < 1e-5);
    }
  }
  // Orthographic without the box: the motion comes back scaled by 2 f / S, which height
  // normalisation removes up to the synthetic skeleton's own height.
  const auto cams = sample_multiview_cameras(g);
  const LocalMotion2D lm = local_motion_2d(j, cams, Projection::Orthographic, 0);
  const Tensor scaled = recover_joints(lm.x, cams, Projection::Orthographic);
  Tensor expect = j.clone();
  for (int64_t t = 0; t < 300; ++t)
    for (int64_t q = 0; q < 22; ++q)
      for (int k = 0; k < 3; ++k)
        expect.set({t, q, k}, float((j.at({t, q, k}) - j.at({0, 0, k})) * 2.0 * kFocal / lm.box_size));
  CHECK(max_abs_diff(scaled, expect) < 1e-4);
  RecoverOptions hn;
  hn.height_norm = HeightNorm::Frame;
  const Tensor normed = recover_joints(lm.x, cams, Projection::Orthographic, hn);
  CHECK(height_normalize(local_motion_3d(normed)).scale.at({100}) == doctest::Approx(1.0).epsilon(2e-2));
  CHECK_ERROR(recover_joints(lm.x, cams, Projection::Perspective), "need the normalisation box size");
  CHECK_ERROR(recover_joints(lm.x.slice(2, 0, 21), cams, Projection::Orthographic), "(V, F, 22, 2)");
}

TEST_CASE("consistency block: noisy views become consistent and closer to the truth") {
  const Tensor j = synthetic_joints(120);
  Generator g(31);
  const auto cams = sample_multiview_cameras(g);
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    const LocalMotion2D lm = local_motion_2d(j, cams, p, 1);
    const Tensor noisy = add_noise(lm.x, 0.02f, g);
    const Tensor c1 = consistent_local_motion(noisy, cams, p, lm.box_size);
    const Tensor c2 = consistent_local_motion(c1, cams, p, lm.box_size);
    INFO(std::string(projection_name(p)));
    CHECK(max_abs_diff(c1, c2) < 1e-5);  // idempotent: a consistent set stays put
    double e_noisy = 0, e_cons = 0;
    const std::vector<float> t = lm.x.to_vector(), a = noisy.to_vector(), b = c1.to_vector();
    for (size_t i = 0; i < t.size(); ++i)
      e_noisy += (a[i] - t[i]) * (a[i] - t[i]), e_cons += (b[i] - t[i]) * (b[i] - t[i]);
    CHECK(e_cons < 0.6 * e_noisy);  // 8 observations, 3 unknowns per point: ~3/8 of the noise power stays
  }
}

TEST_CASE("view_disagreement: 0 for views of one motion, growing with the noise, 1-ish for another motion") {
  const Tensor full = synthetic_joints(90);
  const Tensor j = full.slice(0, 0, 60).contiguous();
  Generator g(32);
  const auto cams = sample_multiview_cameras(g);
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    INFO(std::string(projection_name(p)));
    const LocalMotion2D lm = local_motion_2d(j, cams, p, 1);
    CHECK(view_disagreement(lm.x, cams, p, lm.box_size) < 1e-5);
    const double small = view_disagreement(add_noise(lm.x, 0.01f, g), cams, p, lm.box_size);
    const double large = view_disagreement(add_noise(lm.x, 0.04f, g), cams, p, lm.box_size);
    MESSAGE("noise 0.01: ", small, ", 0.04: ", large);
    CHECK(small > 1e-3);
    CHECK(large > 3 * small);
    // One view replaced by the view of the clip a second later: well above noise of 1% of the box.
    Tensor mixed = lm.x.contiguous().clone();
    const Tensor other = local_motion_2d(full.slice(0, 30, 90).contiguous(), cams, p, 1).x.contiguous();
    const int64_t per_view = mixed.numel() / mixed.size(0);
    std::copy(other.data(), other.data() + per_view, mixed.data());
    const double swapped = view_disagreement(mixed, cams, p, lm.box_size);
    MESSAGE("one view of another motion: ", swapped);
    CHECK(swapped > 2 * small);
    CHECK(swapped < 1.0);
  }
  CHECK(view_disagreement(Tensor::zeros({4, 10, 22, 2}), cams, Projection::Orthographic, 0) == 0.0);
}

TEST_CASE("chirality: a mirror-image body is found and reflected, its labels kept; a proper one is kept") {
  const Tensor j = synthetic_joints(40);
  CHECK(mirrored_share(j) < 0.05);
  bool swapped = true;
  CHECK(max_abs_diff(fix_chirality(j, &swapped), j) == 0);
  CHECK_FALSE(swapped);
  // Left and right labels swapped: the hips face back, the toes ahead — a mirror-image body.
  static constexpr std::array<int, 22> other = {0,  2,  1,  3,  5,  4,  6,  8,  7,  9,  11,
                                                10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20};
  Tensor m = Tensor::empty(j.shape());
  const Tensor jc = j.contiguous();
  for (int64_t t = 0; t < 40; ++t)
    for (int k = 0; k < 22; ++k)
      std::copy_n(jc.data() + (t * 22 + other[static_cast<size_t>(k)]) * 3, 3, m.data() + (t * 22 + k) * 3);
  CHECK(mirrored_share(m) > 0.95);
  // Fixed by the reflection x -> -x: a proper body again, every joint keeping its label (its left
  // wrist is m's left wrist reflected), y and z unchanged.
  const Tensor f = fix_chirality(m, &swapped);
  CHECK(swapped);
  CHECK(mirrored_share(f) < 0.05);
  for (int64_t t = 0; t < 40; t += 13)
    for (int k : {0, 1, 20, 21}) {
      CHECK(f.at({t, k, 0}) == -m.at({t, k, 0}));
      CHECK(f.at({t, k, 1}) == m.at({t, k, 1}));
      CHECK(f.at({t, k, 2}) == m.at({t, k, 2}));
    }
  CHECK(chirality("feet") == Chirality::Feet);
  CHECK(std::string(chirality_name(Chirality::None)) == "none");
  CHECK(m23::testing::error_of([] { (void)chirality("hands"); }).find("known: feet, none") !=
        std::string::npos);
  CHECK(m23::testing::error_of([] {
          (void)mirrored_share(Tensor::zeros({4, 21, 3}));
        }).find("(F, 22, 3)") != std::string::npos);
  CHECK(mirrored_share(Tensor::zeros({4, 22, 3})) == 0.0);  // no facing, no feet: nothing counted
}

TEST_CASE("recover_joints on the HumanML3D sample") {
  const std::filesystem::path file =
      std::filesystem::path(M23_SHARED_DIR) / "data/humanml3d_sample/new_joints/012314.npy";
  if (!std::filesystem::exists(file)) {
    m23::testing::skip(file.string() + " is absent");
    return;
  }
  const Tensor j = load_npy(file);
  REQUIRE(j.ndim() == 3);
  Generator g(2026);
  const auto cams = sample_multiview_cameras(g);
  for (Projection p : {Projection::Orthographic, Projection::Perspective}) {
    const LocalMotion2D lm = local_motion_2d(j, cams, p, g);
    double mx = 0;
    for (float x : lm.x.to_vector()) mx = std::max(mx, double(std::abs(x)));
    CHECK(mx < 1.2);
    RecoverOptions ro;
    ro.box_size = lm.box_size;
    ro.origin = Eigen::Vector3d(j.at({0, 0, 0}), j.at({0, 0, 1}), j.at({0, 0, 2}));
    CHECK(max_abs_diff(recover_joints(lm.x, cams, p, ro), j) < 1e-5);
  }
}
