#include "pipeline/train_step.h"

#include <cmath>
#include <limits>
#include <optional>

#include "diffusion/gaussian.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::pipeline {

std::vector<std::pair<std::string, Tensor>> trainable_parameters(const nn::Denoiser& model,
                                                                 const nn::TextEncoder& text) {
  std::vector<std::pair<std::string, Tensor>> out = model.named_trainable_parameters();
  for (auto& [name, p] : text.named_trainable_parameters()) out.emplace_back("text." + name, p);
  return out;
}

namespace {

// A video sample's entries that do not count (joints at or below the confidence threshold, joints
// its joint set lacks, padding) hold its pelvis (views_from_2d), which the channel statistics turn
// into outliers: with 3D data in the statistics a point the 3D clips keep a few centimetres from
// the pelvis (spine, collars) has a std of 0.01 box units, so the pelvis is 20 stds from its mean,
// and 7 of the 44 channels of every Penn sample held such constants (9-23 stds off) (measured:
// experiments/REPORT.md, "Why jumping jacks do not reach 3D"). They do not count in the loss; in
// the input they now hold the channel mean, 0 after normalisation, as they do when no statistics
// cover them (video data alone). 3D samples are left as they are.
Tensor neutral_where_masked(const Tensor& x0, const ViewBatch& batch) {
  bool any = false;
  for (const uint8_t v : batch.video) any = any || v != 0;
  if (!any) return x0;
  M23_CHECK(batch.loss_mask.shape() == x0.shape(), "train_step: loss mask {} for x0 {}",
            batch.loss_mask.shape(), x0.shape());
  M23_CHECK(static_cast<int64_t>(batch.video.size()) == x0.size(0),
            "train_step: {} video flags for a batch of {}", batch.video.size(), x0.size(0));
  Tensor out = x0.contiguous().clone();
  const Tensor m = batch.loss_mask.contiguous();
  const int64_t per = x0.numel() / x0.size(0);
  for (int64_t b = 0; b < x0.size(0); ++b) {
    if (batch.video[static_cast<size_t>(b)] == 0) continue;
    float* o = out.data() + b * per;
    const float* k = m.data() + b * per;
    for (int64_t i = 0; i < per; ++i)
      if (k[i] == 0.f) o[i] = 0.f;
  }
  return out;
}

}  // namespace

StepStats train_step(TrainContext& ctx, const ViewBatch& batch, const TrainStepOptions& options) {
  const Tensor& x = batch.x0;
  const int64_t C = ctx.model.config().channels;  // 44; 263 for the MDM-3D baseline's features
  M23_CHECK(x.defined() && x.ndim() == 4 && x.size(2) == C, "train_step: x0 must be (B, V, {}, F), got {}", C,
            shape_str(x));
  const int64_t B = x.size(0), V = x.size(1), F = x.size(3);
  const bool mv = ctx.model.config().multiview;
  M23_CHECK(
      static_cast<int64_t>(batch.captions.size()) == B && static_cast<int64_t>(batch.lengths.size()) == B,
      "train_step: {} captions and {} lengths for a batch of {}", batch.captions.size(), batch.lengths.size(),
      B);

  // Everything random comes from ctx.gen, in this order: steps, noise, captions, cameras.
  const Tensor x0 = neutral_where_masked(ctx.stats.normalize(x), batch);
  M23_CHECK(options.steps.empty() || static_cast<int64_t>(options.steps.size()) == B,
            "train_step: {} fixed steps for a batch of {}", options.steps.size(), B);
  M23_CHECK(!options.noise.defined() || options.noise.shape() == x.shape(),
            "train_step: fixed noise {} for x0 {}", shape_str(options.noise), shape_str(x));
  const std::vector<int64_t> t =
      options.steps.empty() ? diffusion::sample_steps(ctx.schedule, B, ctx.gen) : options.steps;
  const bool world = mv && V > 1 && options.world_noise;
  M23_CHECK(options.noise.defined() || !world || static_cast<int64_t>(batch.cameras.size()) == B,
            "train_step: world noise needs the batch's cameras (video data have none)");
  const Tensor noise = options.noise.defined() ? options.noise
                       : world                 ? world_noise(batch.cameras, F, ctx.gen)
                                               : randn(x.shape(), ctx.gen);
  const Tensor x_t = diffusion::q_sample(ctx.schedule, x0, t, noise);

  StepStats st;
  std::vector<std::string> captions = batch.captions;
  const std::vector<float> drop_text = rand({B}, ctx.gen).to_vector();
  for (int64_t b = 0; b < B; ++b)
    if (drop_text[static_cast<size_t>(b)] < options.text_dropout) {
      captions[static_cast<size_t>(b)].clear();
      ++st.captions_dropped;
    }
  Tensor cam;
  if (mv) {
    M23_CHECK(batch.cam.shape() == Shape({B, V, 5}), "train_step: cam must be ({}, {}, 5), got {}", B, V,
              batch.cam.shape());
    cam = batch.cam.clone();
    const std::vector<float> drop_cam = rand({B * V}, ctx.gen).to_vector();
    for (int64_t i = 0; i < B * V; ++i)
      if (drop_cam[static_cast<size_t>(i)] < options.camera_dropout) {
        for (int k = 0; k < 5; ++k) cam.data()[i * 5 + k] = 0.f;
        ++st.cameras_dropped;
      }
  }

  // This process's rows (all of them with one process).
  M23_CHECK(
      options.shards >= 1 && options.shard >= 0 && options.shard < options.shards && B % options.shards == 0,
      "train_step: shard {} of {} for a batch of {} (the batch must divide into equal shards)", options.shard,
      options.shards, B);
  Tensor xt_s = x_t, x0_s = x0, mask_s = batch.loss_mask, cam_s = cam, x0box_s = x;
  std::vector<uint8_t> video_s = batch.video;
  std::vector<int64_t> t_s = t, len_s = batch.lengths;
  double part = 1;  // this shard's valid entries over the whole batch's
  if (options.shards > 1) {
    const int64_t n = B / options.shards, b0 = n * options.shard;
    std::vector<int64_t> rows(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) rows[static_cast<size_t>(i)] = b0 + i;
    const auto valid = [](const Tensor& m) {
      const Tensor c = m.contiguous();
      int64_t k = 0;
      for (int64_t i = 0; i < c.numel(); ++i) k += c.data()[i] != 0.f;
      return k;
    };
    const int64_t all = valid(batch.loss_mask);
    xt_s = index_select(x_t, 0, rows);
    x0_s = index_select(x0, 0, rows);
    x0box_s = index_select(x, 0, rows);
    if (!video_s.empty()) video_s.assign(batch.video.begin() + b0, batch.video.begin() + b0 + n);
    mask_s = index_select(batch.loss_mask, 0, rows);
    if (cam.defined()) cam_s = index_select(cam, 0, rows);
    t_s.assign(t.begin() + b0, t.begin() + b0 + n);
    len_s.assign(batch.lengths.begin() + b0, batch.lengths.begin() + b0 + n);
    captions = std::vector<std::string>(captions.begin() + b0, captions.begin() + b0 + n);
    part = all > 0 ? static_cast<double>(valid(mask_s)) / static_cast<double>(all) : 0.0;
  }

  ctx.optim.zero_grad();
  const nn::TextMemory mem = ctx.text.encode(captions);
  const Tensor pred = ctx.model.forward(xt_s, t_s, mem.tokens, mem.lengths, len_s, cam_s);
  Tensor loss = diffusion::x0_loss(pred, x0_s, mask_s);
  if (options.shards > 1) loss = loss * static_cast<float>(part);
  st.loss = loss.item();
  if (options.foot_contact != 0 || options.foot_velocity != 0) {
    M23_CHECK(C == kChannels, "train_step: the foot losses need the {} 2D channels, not {}", kChannels, C);
    const Tensor sd = ctx.stats.std.contiguous();
    const float scale = std::sqrt(0.5f * (sd.data()[42] * sd.data()[42] + sd.data()[43] * sd.data()[43]));
    std::vector<float> abar;
    for (const int64_t step : t_s)
      abar.push_back(static_cast<float>(ctx.schedule.alpha_bars[static_cast<size_t>(step)]));
    const Tensor pred_box = ctx.stats.denormalize(pred);
    for (const bool velocity : {false, true}) {
      const double weight = velocity ? options.foot_velocity : options.foot_contact;
      if (weight == 0) continue;
      M23_CHECK(std::isfinite(weight) && weight > 0, "train_step: foot loss weight {}", weight);
      const double speed = velocity ? std::numeric_limits<double>::infinity() : options.foot_contact_speed;
      const Tensor feet = foot_contact_mask(x0box_s, mask_s, len_s, video_s, speed);
      Tensor term = foot_contact_loss(pred_box, feet, scale, abar, velocity ? x0box_s : Tensor());
      if (options.shards > 1) {  // this shard's part of the whole batch's entries
        const Tensor all = foot_contact_mask(x, batch.loss_mask, batch.lengths, batch.video, speed);
        const double n_all = sum(all).item(), n_here = sum(feet).item();
        term = term * static_cast<float>(n_all > 0 ? n_here / n_all : 0.0);
      }
      (velocity ? st.foot_velocity : st.foot_contact) = term.item();
      loss = loss + term * static_cast<float>(weight);
    }
  }
  M23_CHECK(std::isfinite(st.loss) && std::isfinite(st.foot_contact) && std::isfinite(st.foot_velocity),
            "train_step: the loss is not finite (x0 {}, foot contact {}, foot velocity {})", st.loss,
            st.foot_contact, st.foot_velocity);
  {
    std::optional<GradReadyScope> scope;
    if (ctx.grad_ready) scope.emplace(ctx.grad_ready);
    loss.backward();
  }
  std::vector<Tensor> params;
  for (auto& [name, p] : trainable_parameters(ctx.model, ctx.text)) params.push_back(p);
  if (ctx.reduce_gradients) ctx.reduce_gradients(params);
  st.grad_norm = nn::clip_grad_norm_(params, options.max_grad_norm);
  ctx.optim.step();
  return st;
}

}  // namespace m23::pipeline
