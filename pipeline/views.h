#pragma once
// The Motion-2-to-3 pipeline's data side (../shared/SPEC.md §1-§4): the one place where motion
// data, cameras and the diffusion model's tensors meet (diffusion/ knows nothing of cameras,
// geometry/ nothing of models).
//
// The model's layout: x (B, V, 44, F), channel 2p + a = coordinate a (x, y) of local point p (21
// root-relative joints, then the next-root point), normalised by the clip's box (normalize_kp_2d)
// and then by a fixed per-channel mean/std (ChannelStats). Letters: B samples, V views, F frames
// (the batch's longest clip; shorter clips are zero beyond their length), P = 22 local points.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "data/batching.h"
#include "geometry/camera.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::pipeline {

inline constexpr int kChannels = 44;
inline constexpr double kMinConfidence = 0.65;  // SPEC §1: video joints at or below do not count

struct ViewBatch {
  Tensor x0;          // (B, V, 44, F) box-normalised local motion (no channel normalisation yet)
  Tensor frame_mask;  // (B, 1, 1, F) 1 for frames < length
  Tensor loss_mask;   // (B, V, 44, F) the frame mask, times the joint confidence mask for video data
  Tensor cam;         // (B, V, 5) relative camera embedding (SPEC §2); zeros for video data
  std::vector<std::vector<geometry::Camera>> cameras;  // (B)(V); empty for video data
  std::vector<double> box_sizes;                       // (B) normalize_kp_2d's S, pixels
  std::vector<int64_t> lengths;                        // (B)
  std::vector<std::string> captions;                   // (B)
  // (B) 1: a video sample (views_from_2d: its camera may move, nothing in it is known to stand
  // still in the world), 0: seen by the virtual cameras of a 3D clip
  std::vector<uint8_t> video;
  geometry::Projection projection = geometry::Projection::Orthographic;
};

// 3D clips seen by virtual cameras that follow the root: views == 1 is the 2D pretraining camera
// (random azimuth, elevation U(-30, 30) degrees), views >= 2 the multi-view stage's V cameras at
// 90-degree steps (360 / V) and 5 degrees elevation. Each sample's cameras and normalisation box
// (reference view drawn at random) come from `gen` in sample order.
ViewBatch views_from_3d(const data::Batch3D& batch, int views, Generator& gen,
                        geometry::Projection projection = geometry::Projection::Orthographic);

// 2D video keypoints (pixels, SMPL-22 order) as one view: root = pelvis, the same local motion with
// next root and box normalisation as the 3D data; a point's loss mask is 1 where its joint (and for
// the next-root point, the next frame's pelvis) has confidence > min_confidence and the joint set
// has it. A sample whose points are all on the root (none counts) is all zeros with a zero loss
// mask (box size 0).
ViewBatch views_from_2d(const data::Batch2D& batch, double min_confidence = kMinConfidence);

// View-consistent noise of the multi-view stage (SPEC §4): per sample n ~ N(0, I) of shape
// (F * 22, 3), mapped through each camera (x, y of R_w2c n) -> (B, V, 44, F). Every view's noise is
// standard normal, and all views see the same 3D noise.
Tensor world_noise(const std::vector<std::vector<geometry::Camera>>& cameras, int64_t frames, Generator& gen);

// The fixed per-channel normalisation of the model's channels: x_model = (x - mean) / std. C = 44
// for the Motion-2-to-3 models; the MDM-3D baseline (pipeline/features3d.h) uses the same with
// C = 263 HumanML3D feature channels (its mean/std from HumanML3D's Mean/Std convention).
struct ChannelStats {
  Tensor mean, std;  // (C)

  // Masked mean and standard deviation of x (B, V, C, F) over (B, V, F) where mask (broadcast to
  // x) is nonzero; a std below 1e-4 is set to 1 (a constant channel stays as it is).
  static ChannelStats estimate(const Tensor& x, const Tensor& mask);
  int64_t channels() const;                            // C (0 when empty)
  Tensor normalize(const Tensor& x) const;             // (B, V, C, F)
  Tensor denormalize(const Tensor& x) const;           // its inverse
  void save(const std::filesystem::path& path) const;  // (2, 44) .npy: mean, std (atomic)
  static ChannelStats load(const std::filesystem::path& path);
};

}  // namespace m23::pipeline
