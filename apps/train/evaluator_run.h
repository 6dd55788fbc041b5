#pragma once
// m23-train --stage evaluator: the T2M evaluator (pipeline/evaluator.h) trained contrastively on a
// 3D dataset's split, into OUT/evaluator.safetensors (atomically, every save_every steps and at
// the end), OUT/log.csv (step, loss, loss_pos, loss_neg, batch_top1, seconds, plus the validation
// split's R-Precision top-1/top-3 and MM Dist at every save when the dataset has one) and
// OUT/loss.png.
#include <cstdint>
#include <filesystem>
#include <string>

#include "pipeline/evaluator.h"

namespace m23::apps {

struct EvaluatorRunOptions {
  std::string data, split = "train", val_split = "val";
  std::filesystem::path out;
  int64_t steps = 2000, save_every = 500;
  pipeline::EvaluatorConfig cfg;
};

// Returns the checkpoint's path. Refuses an existing OUT/evaluator.safetensors (it does not resume).
std::filesystem::path run_evaluator_training(const EvaluatorRunOptions& options);

}  // namespace m23::apps
