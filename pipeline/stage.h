#pragma once
// The training stages (SPEC §6-§8), one name table: the spelling of m23-train's --stage and of the
// "stage" key of a trainer checkpoint's metadata (the strings are part of the file format: old
// checkpoints must keep loading).
//   2d         MDM2D on 3D clips through one random camera each and/or 2D video keypoints
//   mv         MDM2DMV on 3D clips through V root-following cameras (from a 2d checkpoint)
//   all        the recipe: 2d on 3D, 2d on video (when given), mv (m23-train runs them in turn)
//   mdm3d      the MDM-3D baseline (SPEC §7) on HumanML3D's 263-dim features
//   evaluator  the T2M evaluator (SPEC §8; pipeline/evaluator.h)
// The denoiser trainer (pipeline/trainer.h) runs 2d, mv and mdm3d (trains_denoiser).
#include <string>
#include <string_view>
#include <vector>

namespace m23::pipeline {

enum class Stage { TwoD, MultiView, All, Mdm3d, Evaluator };

const char* to_string(Stage stage);
// The stage of a name; an unknown name is an error listing the valid ones.
Stage parse_stage(std::string_view name);
std::vector<std::string> stage_names();  // in the table's order: 2d, mv, all, mdm3d, evaluator
// 2d, mv, mdm3d: the stages one denoiser Trainer runs.
bool trains_denoiser(Stage stage);

}  // namespace m23::pipeline
