#pragma once
// Left-right mirroring of motion and captions (HumanML3D's swap_left_right and its "M" copies):
// x -> −x (3D joints in the HumanML3D frame, 2D keypoints in image x), the SMPL-22 left/right joint
// pairs swapped, and left/right words of the caption swapped (text::mirror_left_right).
// Mirroring twice is the identity (bit for bit: negation and swaps are exact).
#include <array>
#include <string>
#include <string_view>
#include <utility>

#include "data/layout.h"
#include "tensor/tensor.h"

namespace m23::data {

// The 8 left/right pairs of SMPL-22 (hips, knees, ankles, feet, collars, shoulders, elbows, wrists).
inline constexpr std::array<std::pair<int, int>, 8> kSmpl22MirrorPairs = {
    {{1, 2}, {4, 5}, {7, 8}, {10, 11}, {13, 14}, {16, 17}, {18, 19}, {20, 21}}};
// Joint j of the mirrored skeleton is joint smpl22_mirror_index()[j] of the original.
const std::array<int, 22>& smpl22_mirror_index();

// (..., 22, C) with C >= 1 (3D joints or 2D keypoints): channel 0 negated, left/right joints swapped.
Tensor mirror_points(const Tensor& points);
// (..., 22) per-joint values (confidence): left/right joints swapped.
Tensor mirror_joint_values(const Tensor& values);
// The same in place on float rows: `frames` frames of 22 joints × `channels` floats (channels 0
// negated when negate_x), for the batcher.
void mirror_rows(float* data, int64_t frames, int channels, bool negate_x);

// The caption of the mirrored motion (text::mirror_left_right; "left" <-> "right" and friends).
std::string mirror_caption(std::string_view caption);

// HumanML3D's mirrored copy: name "M" + name, joints mirrored, caption texts and tokens mirrored.
Clip3D mirror_clip(const Clip3D& clip);

}  // namespace m23::data
