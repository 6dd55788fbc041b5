#pragma once
// m23-train's pieces below the command line: reading and checking the data directories, and one
// run directory trained to a step count (checkpoint, log.csv, loss.png, progress line).
#include <cstdint>
#include <filesystem>
#include <string>

#include "dist/dist.h"
#include "pipeline/trainer.h"

namespace m23::apps {

// The data of a run: `data` a 3D dataset (HumanML3D layout), `data2d` a 2D keypoint dataset
// (meta.json layout); either may be empty. Errors name the flag and the directory: a directory
// that does not exist, one of the other layout, a split without clips.
pipeline::TrainData read_train_data(const std::string& data, const std::string& data2d,
                                    const std::string& split);

struct RunOptions {
  std::filesystem::path out;  // the run directory
  int64_t steps = 1000;       // train until this many steps in all
  int64_t save_every = 500;
  bool keep = false;     // also checkpoint_STEP.safetensors at every save
  bool resumed = false;  // continue OUT/log.csv up to the trainer's step
  std::string label = "train";
  // Set in a data-parallel run (m23-train under mpirun): its figures go into the progress line and
  // the end-of-run summary; rank 0 alone writes the run directory and prints progress.
  const dist::GradientReducer* reducer = nullptr;
};

// Trains `t` until options.steps (nothing when it is there already), saving every save_every
// steps and at the end; returns OUT/checkpoint.safetensors.
std::filesystem::path run_training(pipeline::Trainer& t, const RunOptions& options);

}  // namespace m23::apps
