// pipeline/views: the model's (B, V, 44, F) tensors from 3D clips and 2D video keypoints, checked
// against geometry's own functions (triangulating the views gives the clip back; video keypoints
// made by a camera equal the camera's local motion), the confidence mask, world noise and the
// channel statistics.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "geometry/local_motion.h"
#include "geometry/triangulation.h"
#include "pipeline/views.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

// Two clips of 30 and 22 frames padded to 30.
data::Batch3D batch3d() {
  return m23::testing::synthetic_batch({30, 22}, {0, 0}, {"a person walks", "a person turns"});
}

// (V, L, 22, 2) of sample b.
Tensor views_of(const ViewBatch& vb, int64_t b) {
  const int64_t V = vb.x0.size(1), L = vb.lengths[static_cast<size_t>(b)];
  return vb.x0.select(0, b).slice(2, 0, L).reshape({V, 22, 2, L}).permute({0, 3, 1, 2}).contiguous();
}

}  // namespace

TEST_CASE("views_from_3d: the views triangulate back to the clip; masks, cameras, embedding") {
  const data::Batch3D b = batch3d();
  Generator gen(7);
  const ViewBatch vb = views_from_3d(b, 4, gen);
  CHECK(vb.x0.shape() == Shape{2, 4, 44, 30});
  CHECK(vb.cam.shape() == Shape{2, 4, 5});
  REQUIRE(vb.cameras.size() == 2);
  for (int64_t s = 0; s < 2; ++s) {
    INFO("sample ", s);
    const int64_t L = b.lengths[static_cast<size_t>(s)];
    geometry::RecoverOptions opt;
    opt.box_size = vb.box_sizes[static_cast<size_t>(s)];
    const Tensor clip = b.joints.select(0, s).slice(0, 0, L).contiguous();
    opt.origin = Eigen::Vector3d(clip.at({0, 0, 0}), clip.at({0, 0, 1}), clip.at({0, 0, 2}));
    const Tensor back = geometry::recover_joints(views_of(vb, s), vb.cameras[static_cast<size_t>(s)],
                                                 geometry::Projection::Orthographic, opt);
    CHECK(m23::testing::max_abs_diff(back, clip) < 1e-4);
    // Padded frames are zero and masked.
    for (int64_t f = L; f < 30; ++f) {
      CHECK(vb.frame_mask.at({s, 0, 0, f}) == 0.f);
      CHECK(vb.loss_mask.at({s, 2, 7, f}) == 0.f);
      CHECK(vb.x0.at({s, 1, 3, f}) == 0.f);
    }
    CHECK(vb.frame_mask.at({s, 0, 0, L - 1}) == 1.f);
    CHECK(vb.loss_mask.at({s, 3, 43, L - 1}) == 1.f);
    // View 0's embedding is [0, sin 0, cos 0, 0, 1]; view 1 is a quarter turn on (|sin| = 1).
    CHECK(vb.cam.at({s, 0, 2}) == doctest::Approx(1.0));
    CHECK(std::abs(vb.cam.at({s, 1, 1})) == doctest::Approx(1.0).epsilon(1e-5));
    CHECK(std::abs(vb.cam.at({s, 1, 2})) < 1e-5);
  }
  // The 2D pretraining camera: one view, elevation within 30 degrees; deterministic for a seed.
  Generator g1(3), g2(3);
  const ViewBatch one = views_from_3d(b, 1, g1), again = views_from_3d(b, 1, g2);
  CHECK(one.x0.shape() == Shape{2, 1, 44, 30});
  CHECK(one.x0.to_vector() == again.x0.to_vector());
  for (const auto& cams : one.cameras)
    CHECK(std::abs(cams[0].elevation()) <= 30 * std::numbers::pi / 180 + 1e-12);
  CHECK(std::abs(one.x0.at({0, 0, 5, 3})) < 1.0);  // box-normalised: within about [-0.83, 0.83]
}

TEST_CASE("views_from_2d: video keypoints by a camera equal its local motion; the confidence mask") {
  const Tensor clip = m23::testing::synthetic_joints(20);
  const geometry::Camera cam(0.7, 0.1, 4.5);
  data::Batch2D b;
  b.keypoints = Tensor::zeros({1, 24, 22, 2});
  b.confidence = Tensor::zeros({1, 24, 22});
  b.lengths = {20};
  b.captions = {"x"};
  b.names = {"v"};
  b.present.fill(true);
  for (int64_t f = 0; f < 20; ++f)
    for (int64_t j = 0; j < 22; ++j) {
      const Eigen::Vector2d px =
          cam.project(Eigen::Vector3d(clip.at({f, j, 0}), clip.at({f, j, 1}), clip.at({f, j, 2})),
                      geometry::Projection::Orthographic);
      b.keypoints.set({0, f, j, 0}, static_cast<float>(px.x()));
      b.keypoints.set({0, f, j, 1}, static_cast<float>(px.y()));
      b.confidence.set({0, f, j}, 0.9f);
    }
  const geometry::LocalMotion2D want =
      geometry::local_motion_2d(clip, {cam}, geometry::Projection::Orthographic, 0);
  ViewBatch vb = views_from_2d(b);
  CHECK(vb.x0.shape() == Shape{1, 1, 44, 24});
  CHECK(vb.box_sizes[0] == doctest::Approx(want.box_size).epsilon(1e-5));
  CHECK(m23::testing::max_abs_diff(views_of(vb, 0), want.x) < 1e-5);
  CHECK(vb.loss_mask.at({0, 0, 10, 5}) == 1.f);
  CHECK(vb.loss_mask.at({0, 0, 10, 21}) == 0.f);  // beyond the length

  // Joint 5 at frame 3 below the threshold: local point 4 (channels 8, 9) does not count there; the
  // pelvis missing at frame 7: nothing of frame 7 counts, nor frame 6's next-root point.
  b.confidence.set({0, 3, 5}, 0.6f);
  b.confidence.set({0, 7, 0}, 0.0f);
  b.keypoints.set({0, 3, 5, 0}, 1e4f);  // garbage under a low confidence must not move the box
  vb = views_from_2d(b);
  CHECK(vb.loss_mask.at({0, 0, 8, 3}) == 0.f);
  CHECK(vb.loss_mask.at({0, 0, 9, 3}) == 0.f);
  CHECK(vb.loss_mask.at({0, 0, 8, 4}) == 1.f);
  for (int64_t ch = 0; ch < 44; ++ch) CHECK(vb.loss_mask.at({0, 0, ch, 7}) == 0.f);
  CHECK(vb.loss_mask.at({0, 0, 42, 6}) == 0.f);
  CHECK(vb.loss_mask.at({0, 0, 40, 6}) == 1.f);
  CHECK(std::abs(vb.x0.at({0, 0, 8, 3})) < 1e-6);  // put on the pelvis
  CHECK(vb.box_sizes[0] < 2 * want.box_size);
  // A joint the set lacks never counts.
  b.present[13] = false;
  vb = views_from_2d(b);
  CHECK(vb.loss_mask.at({0, 0, 24, 10}) == 0.f);
}

TEST_CASE("world noise: standard normal in every view, one 3D noise behind all views") {
  Generator gen(1);
  std::vector<std::vector<geometry::Camera>> cams(3, geometry::sample_multiview_cameras(gen));
  const Tensor n = world_noise(cams, 200, gen);
  CHECK(n.shape() == Shape{3, 4, 44, 200});
  for (int64_t v = 0; v < 4; ++v) {
    const auto x = n.select(1, v).contiguous().to_vector();
    double s = 0, q = 0;
    for (float e : x) s += e, q += double(e) * e;
    const double m = s / double(x.size()), sd = std::sqrt(q / double(x.size()) - m * m);
    CHECK(std::abs(m) < 0.03);
    CHECK(std::abs(sd - 1) < 0.03);
  }
  // Views 0 and 2 look from opposite sides: their x components are the same noise mirrored.
  double dot = 0, n0 = 0, n2 = 0;
  for (int64_t f = 0; f < 200; ++f)
    for (int64_t p = 0; p < 22; ++p) {
      const double a = n.at({1, 0, 2 * p, f}), c = n.at({1, 2, 2 * p, f});
      dot += a * c, n0 += a * a, n2 += c * c;
    }
  CHECK(dot / std::sqrt(n0 * n2) < -0.99);
}

TEST_CASE("ChannelStats: masked estimate, round trip, constant channels, files") {
  Generator gen(2);
  Tensor x = randn({3, 2, 44, 10}, gen) * 2.f + 1.f;
  Tensor mask = Tensor::ones({3, 1, 1, 10});
  for (int64_t f = 5; f < 10; ++f) mask.set({2, 0, 0, f}, 0.f);
  for (int64_t f = 5; f < 10; ++f) x.set({2, 0, 7, f}, 1e6f);  // masked out
  for (int64_t b = 0; b < 3; ++b)
    for (int64_t v = 0; v < 2; ++v)
      for (int64_t f = 0; f < 10; ++f) x.set({b, v, 40, f}, 0.25f);  // constant
  const ChannelStats s = ChannelStats::estimate(x, mask);
  // Every channel's mean and (population) std over the unmasked entries, computed here.
  for (int64_t c = 0; c < 44; ++c) {
    double sum = 0, sq = 0, n = 0;
    for (int64_t b = 0; b < 3; ++b)
      for (int64_t v = 0; v < 2; ++v)
        for (int64_t f = 0; f < 10; ++f) {
          if (mask.at({b, 0, 0, f}) == 0.f) continue;
          const double e = x.at({b, v, c, f});
          sum += e, sq += e * e, n += 1;
        }
    const double mean = sum / n, sd = std::sqrt(std::max(0.0, sq / n - mean * mean));
    INFO("channel ", c);
    CHECK(n == 50);  // 3 x 2 x 10 minus clip 2's 5 masked frames in both views
    CHECK(s.mean.at({c}) == doctest::Approx(mean).epsilon(1e-5));
    if (c != 40) CHECK(s.std.at({c}) == doctest::Approx(sd).epsilon(1e-4));
  }
  CHECK(s.mean.at({7}) < 3.0);  // the masked 1e6 entries did not count
  CHECK(s.std.at({40}) == 1.f);
  CHECK(s.mean.at({40}) == doctest::Approx(0.25));
  const Tensor y = s.normalize(x);
  CHECK(y.at({0, 1, 40, 3}) == doctest::Approx(0.0));
  // The round trip to float precision (relative to the value: the masked entries are 1e6).
  const Tensor back_x = s.denormalize(y);
  for (int64_t i = 0; i < x.numel(); ++i) {
    const float a = back_x.data()[i], e = x.data()[i];
    CHECK(std::abs(a - e) <= 1e-5f * std::max(1.f, std::abs(e)));
  }
  m23::testing::TempDir dir;
  s.save(dir / "stats.npy");
  const ChannelStats back = ChannelStats::load(dir / "stats.npy");
  CHECK(back.mean.to_vector() == s.mean.to_vector());
  CHECK(back.std.to_vector() == s.std.to_vector());
  save_npy(dir / "bad.npy", Tensor::zeros({2, 44}));
  CHECK(m23::testing::error_of([&] { (void)ChannelStats::load(dir / "bad.npy"); }).find("std 0") !=
        std::string::npos);
}
