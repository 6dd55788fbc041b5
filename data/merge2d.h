#pragma once
// m23-data merge2d: several 2D layouts (data/layout.h) -> one, so that one --data2d can hold video
// keypoints of different sources (synth2d of 3D clips the 3D stage does not get, Penn Action's real
// keypoints, ...).
//
// Joint sets: when every input has the same one it is kept; otherwise every clip is mapped to
// smpl22 (geometry/keypoints.h to_smpl22: the joints a set has are copied, pelvis and neck derived,
// the joints it lacks get confidence 0 and position 0), which is exactly what the trainer does with
// a penn13 or coco17 dataset, so a merged clip trains as its source would. The frame rates must
// agree (resampling keypoints with their confidences is not done here). Clip names must be unique
// across the inputs (an error names the name and both inputs). Each input's train/val/test split is
// kept. The licence is the inputs' licences in input order, each as "<dir name>: <licence>" (a
// source without one is "<dir name>: none recorded"), joined by " | ".
#include <filesystem>
#include <vector>

#include "data/import_common.h"

namespace m23::data {

Imported2D merge2d(const std::vector<std::filesystem::path>& inputs);

}  // namespace m23::data
