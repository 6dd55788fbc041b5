#pragma once
// Linear resampling of motion over time, as Motion-2-to-3's upsample_motion does it
// (torch.nn.functional.interpolate, mode 'linear', align_corners=True): the first and last frames
// are kept and output frame i samples the input at t = i · (F − 1) / (F' − 1).
//
// Frame counts: F' = int(F · dst_fps / src_fps) (truncated, computed in double as Python does);
// HumanML3D's 20 fps -> the model's 30 fps gives F' = int(1.5 F) (SPEC §1). Because both end frames
// are kept, the output's true rate is (F' − 1) / (F − 1) · src_fps, not dst_fps: 0.2–6% off for
// short clips. That is the model's own convention (resample_fps: the 20 -> 30 fps of its data and
// the 30 -> 20 fps of its evaluation, as the published code does), and only that.
//
// Converting recorded motion to a dataset's rate (the importers, m23-data's converters, HumanML3D
// features) uses resample_rate instead: samples at exactly dst_fps, so that 120 -> 20 fps is every
// 6th frame as HumanML3D's own conversion (data[::6]) and a clip keeps its duration.
#include <cstdint>

#include "tensor/tensor.h"

namespace m23::geometry {

// int(frames · dst_fps / src_fps); both rates must be > 0.
int64_t resampled_length(int64_t frames, double src_fps, double dst_fps);

// x (F, ...) -> (frames, ...): linear in time over dim 0 (any trailing shape, e.g. (F, J, C) or
// (F, C)). F >= 1 and frames >= 1; a single input frame is repeated; frames == 1 keeps frame 0.
Tensor resample_length(const Tensor& x, int64_t frames);
// x (F, ...) at src_fps -> (resampled_length(F, src_fps, dst_fps), ...).
Tensor resample_fps(const Tensor& x, double src_fps, double dst_fps);

// The number of frames resample_rate gives: every t = i · src_fps / dst_fps within the input's span,
// floor((F − 1) · dst_fps / src_fps) + 1 (so 166 frames at 120 fps -> 28 at 20 fps, 90 at 30 -> 60).
int64_t rate_length(int64_t frames, double src_fps, double dst_fps);
// x (F, ...) at src_fps -> (rate_length(F, ...), ...) at exactly dst_fps: output frame i is the input
// at time i / dst_fps, linear between its two neighbouring frames (an exact frame where t is whole).
Tensor resample_rate(const Tensor& x, double src_fps, double dst_fps);

}  // namespace m23::geometry
