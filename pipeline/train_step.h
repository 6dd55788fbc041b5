#pragma once
// One training step of the Motion-2-to-3 denoisers (SPEC §4, §6) on a ViewBatch: draw the steps
// and the noise (view-consistent world noise for the multi-view stage), q_sample, classifier-free
// guidance dropout (the caption -> "" with p = 0.1, each view's camera embedding zeroed with
// p = 0.1), encode the captions, predict x0, the masked x0 loss, backward, the gradient reduction
// hook, clipping, AdamW. The text encoder trains with the denoiser (its parameters are in the same
// optimizer); in the multi-view stage the caller freezes the base (Denoiser::freeze_base) and
// typically the text encoder.
//
// Gradient reduction happens here and only here (TrainContext::reduce_gradients): a data-parallel
// trainer over several processes installs an all-reduce of the trainable gradients without touching
// the models.
#include <cstdint>
#include <functional>
#include <vector>

#include "diffusion/schedule.h"
#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "nn/modules/optim.h"
#include "pipeline/foot_contact.h"
#include "pipeline/views.h"
#include "tensor/autograd.h"
#include "tensor/rng.h"

namespace m23::pipeline {

inline constexpr double kTextDropout = 0.1, kCameraDropout = 0.1, kMaxGradNorm = 0.5;  // SPEC §4, §6

struct TrainStepOptions {
  double text_dropout = kTextDropout;
  double camera_dropout = kCameraDropout;
  double max_grad_norm = kMaxGradNorm;
  // The foot-contact loss's weight (pipeline/foot_contact.h; 0: the published x0 loss alone) and
  // its contact speed (box units per frame).
  double foot_contact = 0;
  double foot_contact_speed = kFootContactSpeed;
  double foot_velocity = 0;  // the velocity form's weight (pipeline/foot_contact.h; 0: none)
  bool world_noise = true;   // multi-view batches (V > 1): noise drawn in 3D and projected (SPEC §4)
  // Fixed draws instead of ctx.gen's (a test's independent check of the loss): the B diffusion
  // steps and the noise (B, V, C, F). Empty / undefined: drawn, as in training.
  std::vector<int64_t> steps;
  Tensor noise;
  // Data-parallel (dist/dist.h): this process computes shard `shard` of `shards` equal row ranges of
  // the batch. Every random draw is still made for the whole batch (so the shards together are the
  // one-process step), and the loss is this shard's part of the whole batch's mean: the sum of the
  // shards' gradients is the one-process gradient. StepStats::loss is then the part (the caller sums).
  int shard = 0, shards = 1;
};

struct TrainContext {
  nn::Denoiser& model;
  nn::TextEncoder& text;
  const diffusion::NoiseSchedule& schedule;
  const ChannelStats& stats;
  nn::AdamW& optim;  // over the trainable parameters of model and text
  Generator& gen;    // steps, noise, dropout of captions and cameras
  // Called with every trainable parameter after backward, before clipping; empty = one process.
  std::function<void(const std::vector<Tensor>& params)> reduce_gradients = {};
  // Installed for the backward pass (tensor/autograd.h GradReadyScope): told of each gradient as it
  // completes, so that a reduction can start before backward ends; empty = none.
  GradReadyFn grad_ready = {};
};

struct StepStats {
  double loss = 0;           // the masked x0 MSE, before the update
  double foot_contact = 0;   // the foot-contact term, unweighted (0 when its weight is 0)
  double foot_velocity = 0;  // the foot-velocity term, unweighted (0 when its weight is 0)
  double grad_norm = 0;      // the total gradient norm before clipping
  // Classifier-free guidance dropout in this step: captions replaced by "", and (mv) views whose
  // camera embedding was zeroed, of B and B x V.
  int64_t captions_dropped = 0, cameras_dropped = 0;
};

StepStats train_step(TrainContext& ctx, const ViewBatch& batch, const TrainStepOptions& options = {});

// AdamW over the trainable parameters of a denoiser and its text encoder, the text encoder's under
// "text." (names key the optimizer state in checkpoints).
std::vector<std::pair<std::string, Tensor>> trainable_parameters(const nn::Denoiser& model,
                                                                 const nn::TextEncoder& text);

}  // namespace m23::pipeline
