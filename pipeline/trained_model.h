#pragma once
// A trained model as a file, without the trainer: reading a trainer checkpoint (pipeline/trainer.h
// writes them) or an export of one for sampling, and writing that export.
//
// Checkpoint (nn/checkpoint.h, one safetensors file): the denoiser under its published names, the
// text encoder under "text.", the AdamW and EMA state, the generator, and in the metadata the
// trainer config, the vocabulary and the channel statistics (JSON). An export holds the weights and
// the metadata only.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "pipeline/stage.h"
#include "pipeline/views.h"

namespace m23::pipeline {

// The trainer config recorded in a trainer checkpoint or an export (errors name the file).
TrainerConfig read_trainer_config(const std::filesystem::path& checkpoint);

// A trained model for sampling (any stage; config.stage says which): the denoiser and text encoder of a
// trainer checkpoint (with the EMA weights when `ema`, the published practice), in eval mode, with its
// statistics and settings.
struct TrainedModel {
  TrainerConfig config;
  int64_t step = 0;
  std::shared_ptr<nn::Denoiser> model;
  std::shared_ptr<nn::TextEncoder> text;
  ChannelStats stats;
};
// What the user says about a model file at load time. text_encoder, clip_vocab: where a CLIP run's
// files are now, if not where its checkpoint records them (moved, another machine): empty = the
// recorded path; a text encoder of another kind than the run's is an error. A published checkpoint
// (pipeline/published.h) records neither: both are required for it. stats and heads apply to
// published checkpoints only (m23's own record theirs).
struct LoadOverrides {
  std::string text_encoder, clip_vocab;
  std::string stats;  // a (2, C) .npy of channel mean and std (ChannelStats::save); empty: the published
  int64_t heads = 0;  // attention heads; 0: the checkpoint's hyper-parameters, else SPEC's 4
};
// An exported checkpoint (export_trained) holds one set of weights: `ema` is then ignored. A published
// checkpoint (pipeline/published.h: the released Motion-2-to-3 .ckpt or its state dict) is read by
// load_published, `ema` ignored.
TrainedModel load_trained(const std::filesystem::path& checkpoint, bool ema = true,
                          const LoadOverrides& overrides = {});

// Writes the weights of a trainer checkpoint (the EMA average when `ema`) with its metadata and no
// optimizer, EMA or generator state: a file a quarter of the size that samples exactly as the
// checkpoint does (load_trained) but cannot be resumed or fine-tuned from (atomic write).
// `add_licences` are appended to the recorded licences (each once): for a model whose data had no
// licence.txt when it was trained.
void export_trained(const std::filesystem::path& checkpoint, const std::filesystem::path& out,
                    bool ema = true, const std::vector<std::string>& add_licences = {});

}  // namespace m23::pipeline
