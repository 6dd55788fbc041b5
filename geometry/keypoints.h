#pragma once
// 2D keypoint clips from pose estimators or datasets: positions (F, J, 2) and confidence (F, J)
// in a named joint set, and their mapping to the SMPL-22 order of HumanML3D (the 2D model's
// joints, SPEC §1) with a mask for the joints a set lacks.
//
// Joint sets:
//   smpl22: the HumanML3D order (geometry/skeleton.h), identity mapping;
//   coco17: nose, left_eye, right_eye, left_ear, right_ear, left_shoulder, right_shoulder,
//           left_elbow, right_elbow, left_wrist, right_wrist, left_hip, right_hip, left_knee,
//           right_knee, left_ankle, right_ankle;
//   penn13: head, left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist,
//           left_hip, right_hip, left_knee, right_knee, left_ankle, right_ankle (Penn Action).
// SMPL joints a set has directly are copied; pelvis = mean of the hips and neck = mean of the
// shoulders (coco17, penn13), head = mean of the ears (coco17) — derived joints take the smaller
// confidence of their sources. spine1-3, collars and feet are absent from coco17 and penn13.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/io_common.h"
#include "tensor/tensor.h"

namespace m23::geometry {

enum class KeypointSet : uint8_t { Smpl22, Coco17, Penn13 };

// "smpl22", "coco17", "penn13"; unknown names are an error listing the known ones.
KeypointSet keypoint_set(std::string_view name);
const char* keypoint_set_name(KeypointSet set);
const std::vector<std::string>& keypoint_joint_names(KeypointSet set);

struct KeypointClip {
  KeypointSet set = KeypointSet::Smpl22;
  Tensor xy;          // (F, J, 2), J = keypoint_joint_names(set).size()
  Tensor confidence;  // (F, J), in [0, 1]
  double fps = 30;
};

struct Smpl22Keypoints {
  Tensor xy;                     // (F, 22, 2); zeros where absent
  Tensor confidence;             // (F, 22); zeros where absent
  std::array<bool, 22> present;  // the set has (or derives) this joint
};

// Checks the clip's shapes and values (finite, confidence in [0, 1]) and maps it to SMPL-22.
Smpl22Keypoints to_smpl22(const KeypointClip& clip);

// ---- Penn Action (../shared/data/penn_action: keypoints.npy, visibility.npy, clips.tsv) ----

struct PennActionClipInfo {
  std::string clip_id, action, pose_view;
  int64_t first_frame = 0, num_frames = 0;
  int width = 0, height = 0;
  bool train = false;
};

class PennAction {
 public:
  // Reads clips.tsv and both arrays; malformed files are errors naming the file (and the line).
  explicit PennAction(const std::filesystem::path& dir);
  // The same from the two arrays and the table's text; `source` (the folder) prefixes errors.
  PennAction(const HostArray& keypoints, const HostArray& visibility, std::string clips_tsv,
             const std::filesystem::path& source);
  const std::vector<PennActionClipInfo>& clips() const { return clips_; }
  // Index of a clip by id ("0001"), or an error.
  size_t find(std::string_view clip_id) const;
  // Clip i as a penn13 KeypointClip (pixels, y down; confidence = visibility 0/1; 30 fps, assumed).
  // The stored left_*/right_* names look mirrored (penn_action/README.md); with anatomical_sides
  // the pairs are swapped so that left_* is the subject's left.
  KeypointClip clip(size_t i, bool anatomical_sides = true) const;

 private:
  std::vector<PennActionClipInfo> clips_;
  std::vector<float> xy_;         // (N, 13, 2)
  std::vector<uint8_t> visible_;  // (N, 13)
  int64_t rows_ = 0;
};

}  // namespace m23::geometry
