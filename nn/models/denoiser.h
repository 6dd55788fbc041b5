#pragma once
// The Motion-2-to-3 denoisers (../shared/SPEC.md §3) with the parameter names of the published code
// (zju3dv/Motion-2-to-3 hmr4d/network/mas/mdm.py MDM2D, mdm_mv.py MDM2DMV with the decoder; the same
// names as ../shared/peer/torch_m23.py), so checkpoints map one-to-one:
//   input_process.poseEmbedding    Linear(C -> D) per frame                  C = 44 channels
//   embed_timestep.time_embed.0/.2 Linear-SiLU-Linear of pe[t]: the time token
//   embed_text                     Linear(512 -> D) on the text tokens: the cross-attention memory
//   embed_cam                      (multi-view) zero-initialised Linear(5 -> D) added to each view's time
//   token seqTransDecoder.layers.N       post-norm decoder layers (nn/modules/transformer.h); multi-view ones
//   first
//                                  attend across the V views (mv_norm, mv_attn, mv_linear)
//   output_process.poseFinal       Linear(D -> C) per frame
//   root_process.poseFinal         (multi-view) Linear(D -> 2): replaces the last 2 channels (next root)
// The sinusoidal table (published as the buffers sequence_pos_encoder.pe and
// embed_timestep.sequence_pos_encoder.pe) is computed, not stored: it has no parameters.
//
// Shapes (batch first): x (B, V, C, F) noisy motion in V views (V = 1 for the 2D model's usual
// use; the 2D model treats views as independent samples), t (B) steps, text (B, M, 512) token
// features, text_len (B) valid tokens, length (B) valid frames, cam (B, V, 5) or undefined ->
// x0 prediction (B, V, C, F). Sequence = [time token; F frame tokens]; frames >= length and text
// tokens >= text_len are masked keys (torch's key_padding_mask).
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "nn/modules/layers.h"
#include "nn/modules/module.h"
#include "nn/modules/transformer.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn {

struct DenoiserConfig {
  int64_t channels = 44;   // SPEC §1: 22 points x 2
  int64_t text_dim = 512;  // CLIP ViT-B/32 token width (SPEC §3)
  int64_t cam_dim = 5;     // SPEC §2: the relative camera embedding
  int64_t dim = 512;
  int64_t layers = 8;
  int64_t heads = 4;
  int64_t ff = 1024;
  float dropout = 0.1f;
  float view_dropout = 0.0f;  // multi-view: the view attention's probability dropout (published 0.1)
  int64_t max_len = 5000;     // rows of the sinusoidal table
  bool multiview = false;     // MDM2DMV (view attention, camera embedding, root head) or MDM2D

  // "paper": 8 layers x 512, 4 heads, ff 1024 (SPEC §3); "small": 4 layers x 128, 4 heads, ff 256,
  // for training in minutes on 2 cores. Unknown names are an error listing both.
  static DenoiserConfig preset(const std::string& name, bool multiview);
  std::string str() const;  // "mv 8x512 h4 ff1024 dropout 0.1"
};

// The text side of one batch (B samples x V views), for inference: the token features through
// embed_text and every layer's cross-attention keys and values, computed once by
// Denoiser::encode_text and reused by every forward on that batch (sampling: all of its steps).
// Valid while the model's weights do not change.
struct DenoiserText {
  int64_t batch = 0, views = 0;
  std::vector<AttentionMemory> layers;
};

class Denoiser : public Module {
 public:
  Denoiser(const DenoiserConfig& cfg, Generator& gen, std::shared_ptr<Generator> dropout_gen = nullptr);

  // See the header comment for the shapes. cam is used by the multi-view model only (undefined =
  // no camera embedding, as the published code's f_cam = None); a 2D model refuses a camera.
  Tensor forward(const Tensor& x, std::span<const int64_t> t, const Tensor& text,
                 std::span<const int64_t> text_len, std::span<const int64_t> length,
                 const Tensor& cam = Tensor());
  // Inference (no grad) with the text encoded once: forward(x, t, encode_text(text, text_len, V),
  // length, cam) is bitwise forward(x, t, text, text_len, length, cam) for x of V views.
  DenoiserText encode_text(const Tensor& text, std::span<const int64_t> text_len, int64_t views);
  Tensor forward(const Tensor& x, std::span<const int64_t> t, const DenoiserText& text,
                 std::span<const int64_t> length, const Tensor& cam = Tensor());

  const DenoiserConfig& config() const { return cfg_; }
  // The multi-view stage's split (SPEC §3): freezes everything, then unfreezes the mv_* blocks, the
  // camera embedding and the root head; with `text_path` also embed_text and every layer's
  // cross-attention (multihead_attn), so that the text conditioning adapts too. A 2D model refuses.
  void freeze_base(bool text_path = false);
  // Multi-view: the root head (root_process.poseFinal, D -> 2) set to the output rows of the
  // next-root channels (output_process.poseFinal rows C-2, C-1), so that a model initialised from
  // a 2D checkpoint starts by predicting the next root as the 2D model does.
  void init_root_from_output();

 private:
  // The pieces of forward: the checks of x, t, length and cam; the token sequence (B, V, L, D);
  // the frames' padding mask (B*V, L); the output heads on the sequence.
  void check_inputs(const Tensor& x, std::span<const int64_t> t, std::span<const int64_t> length,
                    const Tensor& cam) const;
  Tensor tokens(const Tensor& x, std::span<const int64_t> t, const Tensor& cam);
  Tensor frame_padding(int64_t B, int64_t V, int64_t L, std::span<const int64_t> length) const;
  Tensor heads(const Tensor& seq);
  // The text memory (B*V, M, D) and its padding mask (B*V, M).
  std::pair<Tensor, Tensor> text_memory(const Tensor& text, std::span<const int64_t> text_len, int64_t V);

  DenoiserConfig cfg_;
  std::shared_ptr<Generator> dropout_gen_;
  std::shared_ptr<PositionalEncoding> pe_;
  std::shared_ptr<Linear> input_, embed_text_, embed_cam_, output_, root_;
  std::shared_ptr<TimestepEmbedder> embed_timestep_;
  std::vector<std::shared_ptr<TransformerDecoderLayer>> layers_;
  std::vector<std::shared_ptr<MVTransformerDecoderLayer>> mv_layers_;
};

}  // namespace m23::nn
