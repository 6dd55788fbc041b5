#pragma once
// A foot-contact loss for the Motion-2-to-3 denoisers (MDM's, Tevet et al. 2023, "lambda_fc",
// carried into the 2D views): where a foot stands still in the training motion, the predicted
// motion's foot should stand still too. Not part of the published recipe (SPEC §4 has only the x0
// loss); m23-train --foot-contact W adds it with weight W (0, the default, leaves it out).
//
// In the model's layout (pipeline/views.h) a view's image position of local point p at frame t is
// root[t] + p[t] (the cameras follow the root, and the next-root point r[t] = root[t+1] - root[t]),
// so a foot's displacement from frame t to t+1 in the view is
//   d[t] = p[t+1] - p[t] + r[t],   t = 0 .. length - 2,
// for the four foot points (SMPL-22 ankles 7, 8 and feet 10, 11: local points 6, 7, 9, 10), in the
// box-normalised units of x0. A foot is in contact at (sample, view, foot, t) when the TARGET's
// |d[t]| (both coordinates) is below `speed` (0.01 box units per frame: about 1.2 cm at 30 fps,
// 0.36 m/s, for a 2.4 m box), t + 1 < length, and the loss mask keeps the foot at t and t+1 and the
// next-root point at t. Video samples (ViewBatch::video) never count: their cameras may move.
//
// The loss is sum over contact entries (both coordinates) of w_b (d_pred / s)^2, divided by the
// number of contact entries: s one scale for both image coordinates (train_step: the RMS of the
// next-root point's two channel stds, ChannelStats, so that it is in about the units of the x0 loss
// on those channels), w_b a per-sample weight (train_step: abar_t of the sample's diffusion step,
// so that the heavily noised steps, whose best x0 is a blur of many motions, hardly count: with
// equal weights at every step, weight 1 taught the mv stage to stand still, experiments/REPORT.md).
// 0 with zero gradients when nothing is in contact.
//
// The velocity form (m23-train --foot-velocity W): sum over every valid entry (the mask with speed
// infinite: the contact condition dropped) of w_b ((d_pred - d_target) / s)^2, divided by their
// number. A squared error of a linear map of x0, so the best prediction is still the posterior
// mean (the x0 loss's): it only weighs the feet's motion in the world, where the local foot and the
// root's step must agree, more. The contact form pulls the prediction towards standing still.
#include <cstdint>
#include <vector>

#include "pipeline/views.h"
#include "tensor/tensor.h"

namespace m23::pipeline {

inline constexpr double kFootContactSpeed = 0.01;     // box units per frame at 30 fps
inline constexpr int kFootPoints[4] = {6, 7, 9, 10};  // local points of SMPL-22 joints 7, 8, 10, 11

// d[t] for the four feet: x (B, V, 44, F) box units -> (B, V, 8, F - 1), channel 2k + a =
// coordinate a of foot k. Differentiable in x.
Tensor foot_displacement(const Tensor& x);

// The contact mask (B, V, 8, F - 1) of the target x0 (B, V, 44, F) (see above); `video` (B) or
// empty (no sample is a video). speed = infinity: every valid entry (the velocity form's mask).
Tensor foot_contact_mask(const Tensor& x0, const Tensor& loss_mask, const std::vector<int64_t>& lengths,
                         const std::vector<uint8_t>& video, double speed = kFootContactSpeed);

// The loss above; pred (B, V, 44, F) in box units (denormalised), scale > 0, weights (B) or empty
// (all 1); target (x0 in box units, pred's shape) defined: the velocity form.
Tensor foot_contact_loss(const Tensor& pred, const Tensor& mask, float scale,
                         const std::vector<float>& weights = {}, const Tensor& target = Tensor());

}  // namespace m23::pipeline
