// pipeline/sample: an oracle model that always predicts one known clip's views makes the sampler
// end on them, and the recovery gives the clip back (also with the consistency block, and with
// DDIM); classifier-free guidance of the denoiser wrapper equals uncond + g (cond - uncond).
#include <doctest/doctest.h>

#include "diffusion/schedule.h"
#include "geometry/local_motion.h"
#include "geometry/retarget.h"
#include "nn/denoiser.h"
#include "nn/text_encoder.h"
#include "pipeline/sample.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tests/pipeline_test_util.h"

using namespace m23;
using namespace m23::pipeline;

TEST_CASE("sample_motions: an oracle's views come back as the clip") {
  const Tensor clip = geometry::test::synthetic_joints(30);
  Generator gen(3);
  const auto cams = sample_cameras(1, 4, gen);
  const geometry::LocalMotion2D lm =
      geometry::local_motion_2d(clip, cams[0], geometry::Projection::Orthographic, 0);
  Tensor x0 = Tensor::empty({1, 4, 44, 30});
  {
    const Tensor c = lm.x.permute({0, 2, 3, 1}).contiguous();  // (V, 22, 2, F)
    std::copy(c.data(), c.data() + c.numel(), x0.data());
  }
  const ChannelStats stats = ChannelStats::estimate(x0, Tensor::ones({1, 1, 1, 30}));
  const Tensor target = stats.normalize(x0);
  int calls = 0;
  const diffusion::Model oracle = [&](const Tensor& x, int64_t) {
    ++calls;
    CHECK(x.shape() == target.shape());
    return target;
  };
  const auto schedule = diffusion::make_schedule();
  SampleOptions opt;
  opt.frames = 30;
  opt.box_size = lm.box_size;
  opt.height_norm = geometry::HeightNorm::None;
  opt.floor = geometry::FloorMode::None;  // the clip is not on a floor
  const Tensor want = geometry::to_humanml3d_convention(clip);
  for (const bool cb : {false, true})
    for (const int steps : {0, 10}) {
      INFO("consistency block ", cb, " steps ", steps);
      opt.consistency_block = cb;
      opt.sampler = steps == 0 ? diffusion::SamplerOptions{}
                               : diffusion::SamplerOptions{diffusion::SamplerKind::Ddim, 10, 0};
      calls = 0;
      Generator g(1);
      const auto out = sample_motions(oracle, cams, stats, schedule, opt, g);
      REQUIRE(out.size() == 1);
      CHECK(calls == (steps == 0 ? 100 : 10));
      CHECK(geometry::test::max_abs_diff(out[0].views, lm.x) < 1e-5);
      CHECK(geometry::test::max_abs_diff(out[0].joints, want) < 1e-4);
    }
  // Height normalisation with an unknown box: a person of the neutral height, the same shape.
  opt.consistency_block = false;
  opt.sampler = {};
  opt.box_size = 0;
  opt.height_norm = geometry::HeightNorm::Frame;
  Generator g(1);
  const Tensor j = sample_motions(oracle, cams, stats, schedule, opt, g)[0].joints;
  CHECK(j.shape() == Shape{30, 22, 3});
  const double head = j.at({0, 15, 1}), foot = std::min(j.at({0, 10, 1}), j.at({0, 11, 1}));
  CHECK(head - foot > 1.2);
  CHECK(head - foot < 2.0);
  // Errors.
  opt.views = 1;
  opt.consistency_block = true;
  CHECK(geometry::test::error_of([&] {
          Generator g2(0);
          (void)sample_motions(oracle, sample_cameras(1, 1, g2), stats, schedule, opt, g2);
        }).find("at least 2 views") != std::string::npos);
}

TEST_CASE("denoiser_model: guidance 1 is the conditional model; g mixes cond and uncond") {
  Generator init(2);
  nn::Denoiser model(test::tiny_denoiser(16, 1, true), init);
  nn::LearnedTextEncoder text(text::Vocabulary::build({"a person jumps"}), test::tiny_text(16), init);
  // A nonzero camera embedding, so that the camera path is exercised.
  {
    NoGradGuard g;
    Tensor w = model.parameter("embed_cam.weight");
    w.copy_(randn(w.shape(), init));
  }
  Generator gen(5);
  const Tensor cam = camera_embeddings(sample_cameras(2, 3, gen));
  const Tensor x = randn({2, 3, 44, 8}, gen);
  const std::vector<std::string> caps = {"a person jumps", "jumps"};
  const Tensor cond = denoiser_model(model, text, caps, cam, 1.0)(x, 40);
  const Tensor uncond = denoiser_model(model, text, {"", ""}, cam, 1.0)(x, 40);
  // The unconditional rows: the empty text with zero cameras (the default, the published), or with
  // the cameras kept.
  const Tensor uncond0 = denoiser_model(model, text, {"", ""}, Tensor::zeros(cam.shape()), 1.0)(x, 40);
  const Tensor mixed = denoiser_model(model, text, caps, cam, 2.5)(x, 40);
  const Tensor mixed_zero = denoiser_model(model, text, caps, cam, 2.5, UncondCamera::Zero)(x, 40);
  const Tensor mixed_keep = denoiser_model(model, text, caps, cam, 2.5, UncondCamera::Keep)(x, 40);
  CHECK(geometry::test::max_abs_diff(cond, uncond) > 1e-3);
  CHECK(geometry::test::max_abs_diff(uncond, uncond0) > 1e-3);  // the camera path matters
  CHECK(geometry::test::max_abs_diff(mixed, mixed_zero) == 0);
  CHECK(geometry::test::max_abs_diff(mixed_zero, uncond0 + (cond - uncond0) * 2.5f) < 1e-4);
  CHECK(geometry::test::max_abs_diff(mixed_keep, uncond + (cond - uncond) * 2.5f) < 1e-4);
  // Guidance 1 runs the conditional rows only: the option does not apply.
  CHECK(geometry::test::max_abs_diff(denoiser_model(model, text, caps, cam, 1.0, UncondCamera::Zero)(x, 40),
                                     cond) == 0);
  CHECK(uncond_camera(uncond_camera_name(UncondCamera::Keep)) == UncondCamera::Keep);
  CHECK(geometry::test::error_of([] { (void)uncond_camera("none"); }).find("zero") != std::string::npos);
}
