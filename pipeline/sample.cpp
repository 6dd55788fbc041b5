#include "pipeline/sample.h"

#include <fmt/format.h>

#include <memory>

#include "diffusion/gaussian.h"
#include "geometry/retarget.h"
#include "geometry/triangulation.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::pipeline {
namespace {

// (B, V, 44, F) sample b -> (V, F, 22, 2)
Tensor views_of(const Tensor& x, int64_t b) {
  const int64_t V = x.size(1), F = x.size(3);
  return x.select(0, b).reshape({V, 22, 2, F}).permute({0, 3, 1, 2}).contiguous();
}

// (V, F, 22, 2) -> into (B, V, 44, F) at b
void put(Tensor& x, int64_t b, const Tensor& v) {
  const int64_t V = x.size(1), F = x.size(3);
  const Tensor c = v.permute({0, 2, 3, 1}).contiguous();  // (V, 22, 2, F)
  std::copy(c.data(), c.data() + V * 44 * F, x.data() + b * V * 44 * F);
}

}  // namespace

std::vector<std::vector<geometry::Camera>> sample_cameras(int64_t batch, int views, Generator& gen,
                                                          double azimuth_step_deg) {
  M23_CHECK(batch >= 1 && views >= 1 && views <= 16, "sample_cameras: batch {} views {}", batch, views);
  std::vector<std::vector<geometry::Camera>> out;
  for (int64_t b = 0; b < batch; ++b) {
    if (views == 1) {
      out.push_back({geometry::sample_pretrain_camera(gen)});
    } else {
      geometry::CameraSampling s;
      s.views = views;
      s.azimuth_step_deg = azimuth_step_deg;
      out.push_back(geometry::sample_multiview_cameras(gen, s));
    }
  }
  return out;
}

Tensor camera_embeddings(const std::vector<std::vector<geometry::Camera>>& cameras) {
  M23_CHECK(!cameras.empty(), "camera_embeddings: no samples");
  const int64_t B = static_cast<int64_t>(cameras.size()), V = static_cast<int64_t>(cameras[0].size());
  Tensor out = Tensor::empty({B, V, 5});
  for (int64_t b = 0; b < B; ++b) {
    const Tensor e = geometry::camera_embedding(cameras[static_cast<size_t>(b)]);
    M23_CHECK(e.size(0) == V, "camera_embeddings: sample {} has {} cameras, sample 0 has {}", b, e.size(0),
              V);
    std::copy(e.data(), e.data() + V * 5, out.data() + b * V * 5);
  }
  return out;
}

UncondCamera uncond_camera(std::string_view name) {
  if (name == "zero") return UncondCamera::Zero;
  if (name == "keep") return UncondCamera::Keep;
  throw Error(fmt::format("unknown unconditional camera '{}' (known: zero, keep)", name));
}

const char* uncond_camera_name(UncondCamera c) { return c == UncondCamera::Zero ? "zero" : "keep"; }

diffusion::Model denoiser_model(nn::Denoiser& model, nn::TextEncoder& text,
                                const std::vector<std::string>& captions, const Tensor& cam, double guidance,
                                UncondCamera uncond_cam) {
  M23_CHECK(!captions.empty(), "denoiser_model: no captions");
  M23_CHECK(std::isfinite(guidance), "denoiser_model: guidance must be finite, got {}", guidance);
  const int64_t B = static_cast<int64_t>(captions.size());
  const bool guided = guidance != 1.0;
  std::vector<std::string> all = captions;
  if (guided) all.insert(all.end(), captions.size(), std::string());
  nn::TextMemory mem;
  {
    NoGradGuard g;
    mem = text.encode(all);
  }
  Tensor cam_all;
  if (model.config().multiview && cam.defined()) {
    const Tensor cam_c = cam.contiguous();
    cam_all =
        !guided ? cam_c
                : concat({cam_c, uncond_cam == UncondCamera::Zero ? Tensor::zeros(cam_c.shape()) : cam_c}, 0);
  }
  // The text's keys and values of every layer, projected at the first step (when the views are
  // known) and reused by the others: the text is the same at every step.
  auto encoded = std::make_shared<nn::DenoiserText>();
  return [&model, mem, cam_all, B, guided, guidance, encoded](const Tensor& x, int64_t t) {
    NoGradGuard g;
    M23_CHECK(x.size(0) == B, "denoiser_model: x has {} samples, the captions {}", x.size(0), B);
    const Tensor xin = guided ? concat({x, x}, 0) : x;
    const int64_t N = xin.size(0), V = x.size(1), F = x.size(3);
    if (encoded->views != V) *encoded = model.encode_text(mem.tokens, mem.lengths, V);
    const std::vector<int64_t> steps(static_cast<size_t>(N), t), lengths(static_cast<size_t>(N), F);
    const Tensor out = model.forward(xin, steps, *encoded, lengths, cam_all);
    if (!guided) return out;
    return diffusion::guided(out.slice(0, 0, B).contiguous(), out.slice(0, B, N).contiguous(), guidance);
  };
}

std::vector<Sample> sample_motions(const diffusion::Model& model,
                                   const std::vector<std::vector<geometry::Camera>>& cameras,
                                   const ChannelStats& stats, const diffusion::NoiseSchedule& schedule,
                                   const SampleOptions& options, Generator& gen,
                                   const diffusion::ProgressFn& progress) {
  M23_CHECK(!cameras.empty(), "sample_motions: no samples");
  const int64_t B = static_cast<int64_t>(cameras.size()), V = options.views, F = options.frames;
  M23_CHECK(F >= 2, "sample_motions: need at least 2 frames, got {}", F);
  for (const auto& c : cameras)
    M23_CHECK(static_cast<int64_t>(c.size()) == V, "sample_motions: {} cameras for {} views", c.size(), V);
  M23_CHECK(V >= 2 || !options.recover,
            "sample_motions: one view has no 3D recovery (draw it with SampleOptions::recover = false)");
  M23_CHECK(options.box_size > 0 || options.projection == geometry::Projection::Orthographic,
            "sample_motions: perspective recovery needs the normalisation box size");

  diffusion::SamplerHooks hooks;
  if (V > 1 && options.world_noise)
    hooks.noise = [&](const Shape& shape, Generator& g) {
      M23_CHECK(shape == Shape({B, V, kChannels, F}), "sample_motions: noise of shape {}", shape);
      return world_noise(cameras, F, g);
    };
  if (options.consistency_block) {
    M23_CHECK(V >= 2, "sample_motions: the consistency block needs at least 2 views");
    hooks.x0 = [&](const Tensor& x0, int64_t) {
      Tensor raw = stats.denormalize(x0).contiguous();
      for (int64_t b = 0; b < B; ++b)
        put(raw, b,
            geometry::consistent_local_motion(views_of(raw, b), cameras[static_cast<size_t>(b)],
                                              options.projection, options.box_size));
      return stats.normalize(raw);
    };
  }
  hooks.progress = progress;
  const Tensor x = stats.denormalize(
      diffusion::sample(schedule, {B, V, kChannels, F}, model, options.sampler, gen, hooks));

  std::vector<Sample> out;
  for (int64_t b = 0; b < B; ++b) {
    Sample s;
    s.views = views_of(x, b);
    s.cameras = cameras[static_cast<size_t>(b)];
    if (!options.recover) {
      out.push_back(std::move(s));
      continue;
    }
    geometry::RecoverOptions ro;
    ro.box_size = options.box_size;
    ro.height_norm = options.height_norm;
    ro.floor = geometry::FloorMode::None;  // applied last, below
    try {
      s.joints = geometry::recover_joints(s.views, s.cameras, options.projection, ro);
      if (V >= 2)
        s.view_disagreement =
            geometry::view_disagreement(s.views, s.cameras, options.projection, options.box_size);
      if (options.chirality == geometry::Chirality::Feet)
        s.joints = geometry::fix_chirality(s.joints, &s.chirality_reflected);
      if (options.humanml3d_convention) s.joints = geometry::to_humanml3d_convention(s.joints);
      if (options.skeleton_fit) {
        geometry::SkeletonFit fit = geometry::fit_skeleton(s.joints, *options.skeleton_fit);
        s.joints = geometry::to_tensor(fit.joints);
        fit.joints = {};
        s.fit = std::move(fit);
      }
      // Last, so that nothing after it lifts the clip again: HumanML3D's placement puts the lowest
      // point of the whole clip on the floor, and the fit keeps one ground level per clip.
      if (options.floor == geometry::FloorMode::Envelope)
        s.joints = geometry::put_on_floor_envelope(s.joints);
    } catch (const Error& e) {
      throw Error(fmt::format("sample_motions: sample {}: {}", b, e.what()));
    }
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace m23::pipeline
