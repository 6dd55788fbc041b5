#pragma once
// The released Motion-2-to-3 model (zju3dv/Motion-2-to-3), sampled without Python: its PyTorch
// Lightning checkpoint (or a state dict converted from it by m23-data convert) read into m23's
// Denoiser by the published parameter names, with the published channel statistics.
//
// What a released checkpoint holds: the network's state dict under "pipeline.denoisermv." (the
// multi-view stage; "pipeline.denoiser2d." or no prefix are found too), its sinusoidal tables as
// persistent buffers (max_len, 1, D) under "sequence_pos_encoder.pe" and
// "embed_timestep.sequence_pos_encoder.pe" (one table, torch's float32 values: loaded as the
// model's state), maybe its settings in "hyper_parameters" (num_heads, the one size the weights'
// shapes do not give). What it does not hold: CLIP's weights (stripped on save: --text-encoder
// clip:ViT-B-32.pt names them) and the channel statistics (the published code's table ALL_200H_NR,
// published_channel_stats(), unless --stats gives others).
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "nn/models/denoiser.h"
#include "pipeline/trained_model.h"
#include "pipeline/views.h"
#include "tensor/io_common.h"

namespace m23::pipeline {

// The published code's channel statistics of its released model (hmr4d/network/mas/statistics.py,
// ALL_200H_NR, at zju3dv/Motion-2-to-3 commit b3f1f1a): mean and std of the 44 channels, (x, y) of
// the 21 root-relative joints 1..21 and the next-root point, in normalize_kp_2d's box units.
ChannelStats published_channel_stats();

// The two positional tables a published state dict may carry (the timestep embedder shares the
// sequence encoder's table, and torch saves it under both names).
inline constexpr const char* kPublishedPeKeys[] = {"sequence_pos_encoder.pe",
                                                   "embed_timestep.sequence_pos_encoder.pe"};

using StateLookup = std::function<const HostArray*(const std::string& key)>;

// The denoiser's sizes from its weights' shapes (channels, width, text width, ff, layers, camera
// width, max_len; multi-view when mv_* weights are there). `heads` is not in the shapes: it is given.
// Errors name `source` and the missing or misshapen weight.
nn::DenoiserConfig infer_denoiser_config(const StateLookup& find, const std::string& source, int64_t heads);

// Loads a published state dict (keys without prefix) into `model`: every parameter must be there
// with its shape, every key must be a parameter or a positional table (loaded as the model's state:
// torch's float32 table differs from m23's by up to ~4e-4; the two names must hold one table).
// `ignore` keys are skipped. Errors name `source` and the key.
void load_denoiser_state(nn::Denoiser& model, const std::vector<std::pair<std::string, HostArray>>& state,
                         const std::string& source, const std::vector<std::string>& ignore = {});

// A published state dict as read from a file: the denoiser's tensors without their prefix.
struct PublishedState {
  std::string format;  // "Lightning checkpoint (zip)", "state dict (safetensors)", ...
  std::string prefix;  // where the denoiser's keys sat: "state_dict.pipeline.denoisermv.", ""
  std::vector<std::pair<std::string, HostArray>> tensors;
  std::string hyper_parameters;             // the plain values of "hyper_parameters" as JSON, or ""
  int64_t step = 0;                         // Lightning's global_step (0 if not stored)
  std::vector<std::string> other_prefixes;  // denoisers the file also holds, not read (a 2D one)
};
// The denoiser of a PyTorch file (torch.save zip or legacy; tensor/io_torch.h) or a safetensors
// file. The denoiser is found by its input projection's name; with several, the multi-view one
// ("denoisermv"). Errors name the file.
PublishedState read_published_state(const std::filesystem::path& path);

// True if `path` is a published model rather than an m23 checkpoint: a PyTorch file, or a
// safetensors file without m23's trainer metadata that holds a denoiser's weights.
bool is_published_checkpoint(const std::filesystem::path& path);

// The released model for sampling and evaluation (load_trained calls it for a published file):
// the denoiser in eval mode, CLIP's text encoder (overrides.text_encoder, required: the checkpoint
// has no CLIP weights; clip_vocab likewise), the channel statistics (overrides.stats, a (2, 44) .npy
// as ChannelStats::save writes, else published_channel_stats()), heads from overrides.heads, else
// the checkpoint's hyper-parameters, else SPEC's 4. The config says stage mv (2d for a 2D denoiser),
// 4 views, and in its licences where the weights came from.
TrainedModel load_published(const std::filesystem::path& path, const LoadOverrides& overrides);

}  // namespace m23::pipeline
