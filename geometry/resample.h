#pragma once
// Linear resampling of motion over time, as Motion-2-to-3's upsample_motion does it
// (torch.nn.functional.interpolate, mode 'linear', align_corners=True): the first and last frames
// are kept and output frame i samples the input at t = i · (F − 1) / (F' − 1).
//
// Frame counts: F' = int(F · dst_fps / src_fps) (truncated, computed in double as Python does);
// HumanML3D's 20 fps -> the model's 30 fps gives F' = int(1.5 F) (SPEC §1); 120 -> 20 is F / 6.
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

}  // namespace m23::geometry
