#pragma once
// Checkpoints: one .safetensors file holding the model, and optionally the AdamW state and the EMA
// weights, so that a checkpoint is written (atomically: temp file + fsync + rename, by
// write_safetensors) and read as one unit.
//
// Layout (all tensors float32):
//   <param name>                  the model's parameters, keyed by their dotted names
//   optim.exp_avg.<param name>    AdamW first moment, for each parameter that has stepped
//   optim.exp_avg_sq.<param name> AdamW second moment
//   ema.<param name>              the EMA weights
// __metadata__ (strings):
//   "format" = "m23-checkpoint-1", "step" = the training step, "config" = the model configuration
//   (a JSON string, by convention), "optim" = "adamw" when the AdamW state is present, with
//   "optim.step.<param name>" = that parameter's AdamW step, "ema.decay" when the EMA is present,
//   "rng.<name>" = "<seed> <offset>" for each named Generator (e.g. the dropout stream), so that a
//   resumed run draws the masks it would have drawn,
//   plus any extra key/values of CheckpointInfo::extra (keys must not collide with these).
// A model parameter name may therefore not start with "optim." or "ema." (refused at save).
//
// Loading validates everything before writing anything: a load that fails leaves the model, the
// optimizer and the EMA untouched.
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "nn/modules/module.h"
#include "nn/modules/optim.h"
#include "tensor/rng.h"

namespace m23::nn {

struct CheckpointInfo {
  int64_t step = 0;
  std::string config;                             // model configuration (JSON by convention)
  std::map<std::string, std::string> extra = {};  // further metadata
};

// Optional parts to save with the model or restore from the file.
struct CheckpointExtras {
  AdamW* optim = nullptr;  // save: its state; load: required in the file, restored
  EMA* ema = nullptr;      // save: its shadow weights; load: required in the file, restored
  // save: each generator's (seed, offset); load: each one required in the file, restored.
  std::map<std::string, Generator*> generators = {};
};

void save_checkpoint(const std::filesystem::path& path, const Module& model, const CheckpointInfo& info,
                     const CheckpointExtras& extras = {});

// The metadata only (step, config, extra), without touching any model.
CheckpointInfo read_checkpoint_info(const std::filesystem::path& path);

// Strict load: the file's model keys must be exactly the model's parameter names with the same
// shapes. A missing key, an unexpected key or a shape mismatch is an m23::Error naming the key and
// the file. If extras.optim (extras.ema) is given, the file must hold that state and it is
// restored. Returns the metadata.
CheckpointInfo load_checkpoint(const std::filesystem::path& path, Module& model,
                               const CheckpointExtras& extras = {});

struct PartialLoadOptions {
  // File keys the model does not have are an error unless this is set (then they are reported).
  bool ignore_unexpected = false;
  // Accept a safetensors file without the m23 metadata (e.g. a PyTorch state dict converted with
  // safetensors.torch.save_file); its step is 0 and its config empty.
  bool allow_foreign = false;
  // Load each parameter from the file's EMA weights ("ema.<name>") instead of "<name>" (a trainer
  // checkpoint's averaged weights, what it samples with). A parameter the file has without an EMA
  // entry (frozen in the run that wrote it) is read from "<name>"; a file with no EMA state at all
  // is an error.
  bool ema = false;
};

struct PartialLoadReport {
  std::vector<std::string> loaded;      // parameters read from the file
  std::vector<std::string> missing;     // parameters absent from the file: left at their values
  std::vector<std::string> unexpected;  // file keys the model has no parameter for (ignored)
  CheckpointInfo info;
};

// Partial load, e.g. a multi-view model initialised from a 2D checkpoint (its mv_* parameters stay
// at their initialisation): loads the keys the file and the model share; shape mismatches are
// still an error. The optimizer and EMA entries of the file are ignored.
PartialLoadReport load_checkpoint_partial(const std::filesystem::path& path, Module& model,
                                          const PartialLoadOptions& options = {});

}  // namespace m23::nn
