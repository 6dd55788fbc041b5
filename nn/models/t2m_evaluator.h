#pragma once
// The text-to-motion evaluator of Guo et al. 2022 (HumanML3D's FID / R-Precision / matching score):
// the modules of text-to-motion's networks/modules.py with their original parameter names, so the
// published checkpoint (finest.tar: movement_encoder, motion_encoder, text_encoder) converts 1:1.
//   MovementConvEncoder  main.0.* (Conv1d), main.3.* (Conv1d), out_net.* (Linear)
//   MotionEncoderBiGRUCo input_emb.*, gru.*_l0[_reverse], output_net.0.* / 1.* / 3.*, hidden (2, 1, H)
//   TextEncoderBiGRUCo   pos_emb.*, input_emb.*, gru.*, output_net.0/1/3.*, hidden (2, 1, H)
// Initialisation as the original's init_weight: xavier_normal_ weights and zero biases for the Conv1d
// and Linear layers, `hidden` ~ N(0, 1), the GRU's PyTorch default. Dropout follows train()/eval().
#include <cstdint>
#include <memory>
#include <span>

#include "nn/modules/conv1d.h"
#include "nn/modules/layers.h"
#include "nn/modules/module.h"
#include "nn/modules/recurrent.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn {

// main = [Conv1d(in, hidden, 4, 2, 1), Dropout(0.2), LeakyReLU(0.2), Conv1d(hidden, out, 4, 2, 1),
// Dropout(0.2), LeakyReLU(0.2)], then out_net = Linear(out, out).
class MovementConvEncoder : public UnaryModule {
 public:
  MovementConvEncoder(int64_t input_size, int64_t hidden_size, int64_t output_size, Generator& gen,
                      std::shared_ptr<Generator> dropout_gen);
  // x (B, T, in) -> (B, T/4, out) (T_out = floor(floor(T/2)/2); T >= 4).
  Tensor forward(const Tensor& x) override;

 private:
  std::shared_ptr<Sequential> main_;
  std::shared_ptr<Linear> out_net_;
};

// input_emb Linear(in, hidden); gru bidirectional GRU(hidden, hidden); output_net = [Linear(2 hidden,
// hidden), LayerNorm(hidden), LeakyReLU(0.2), Linear(hidden, out)]; `hidden` (2, 1, hidden) is h0.
class MotionEncoderBiGRUCo : public Module {
 public:
  MotionEncoderBiGRUCo(int64_t input_size, int64_t hidden_size, int64_t output_size, Generator& gen);
  // inputs (B, T, in), lengths (B) in [1, T] (already in GRU steps) -> output_net(cat(h_n[0], h_n[1]))
  // (B, out).
  Tensor forward(const Tensor& inputs, std::span<const int64_t> lengths);

  GRU& gru() const { return *gru_; }

 private:
  std::shared_ptr<Linear> input_emb_;
  std::shared_ptr<GRU> gru_;
  std::shared_ptr<Sequential> output_net_;
  Tensor hidden_;
};

// pos_emb Linear(pos, word); input_emb Linear(word, hidden); the rest as MotionEncoderBiGRUCo.
class TextEncoderBiGRUCo : public Module {
 public:
  TextEncoderBiGRUCo(int64_t word_size, int64_t pos_size, int64_t hidden_size, int64_t output_size,
                     Generator& gen);
  // word_embs (B, L, word), pos_onehot (B, L, pos), cap_lens (B) in [1, L] -> (B, out). The GRU
  // reads input_emb(word_embs + pos_emb(pos_onehot)).
  Tensor forward(const Tensor& word_embs, const Tensor& pos_onehot, std::span<const int64_t> cap_lens);

  GRU& gru() const { return *gru_; }

 private:
  std::shared_ptr<Linear> pos_emb_, input_emb_;
  std::shared_ptr<GRU> gru_;
  std::shared_ptr<Sequential> output_net_;
  Tensor hidden_;
};

struct T2MEvaluatorConfig {
  int64_t dim_pose = 263;         // HumanML3D features; the movement encoder drops the last 4 (feet)
  int64_t movement_hidden = 512;  // dim_movement_enc_hidden
  int64_t movement_latent = 512;  // dim_movement_latent
  int64_t motion_hidden = 1024;   // dim_motion_hidden
  int64_t text_word = 300;        // dim_word (GloVe)
  int64_t text_pos = 15;          // dim_pos_ohot
  int64_t text_hidden = 512;      // dim_text_hidden
  int64_t coemb = 512;            // dim_coemb_hidden: both embeddings' size
  int64_t unit_length = 4;        // frames per movement step (the two stride-2 convolutions)
  int64_t movement_input() const { return dim_pose - 4; }
  // The original sizes (the published finest.tar).
  static T2MEvaluatorConfig original() { return {}; }
  // Every size small (tests, smoke runs): dim_pose 12 (8 movement inputs), hidden sizes 16/16/16,
  // latents 12, word 10, pos 5, coemb 8.
  static T2MEvaluatorConfig tiny();
};

// The evaluator as finest.tar holds it: movement_encoder, motion_encoder, text_encoder.
class T2MEvaluator : public Module {
 public:
  // dropout_gen drives the movement encoder's dropouts in training mode (null: a Generator seeded
  // from gen's seed).
  T2MEvaluator(const T2MEvaluatorConfig& cfg, Generator& gen,
               std::shared_ptr<Generator> dropout_gen = nullptr);

  // features (B, T, movement_input()) normalised HumanML3D features without the 4 foot contacts,
  // lengths (B) in frames, each in [unit_length, T] -> (B, coemb). The motion encoder runs
  // lengths / unit_length steps (the original's m_lens // unit_length). Gradients flow through both
  // encoders (freeze movement_encoder with set_trainable(false) to train the matcher as the original).
  Tensor encode_motion(const Tensor& features, std::span<const int64_t> lengths);
  // word_embs (B, L, text_word), pos_onehot (B, L, text_pos), cap_lens (B) in [1, L] -> (B, coemb).
  Tensor encode_text(const Tensor& word_embs, const Tensor& pos_onehot, std::span<const int64_t> cap_lens);

  const T2MEvaluatorConfig& config() const { return cfg_; }
  MovementConvEncoder& movement_encoder() const { return *movement_; }
  MotionEncoderBiGRUCo& motion_encoder() const { return *motion_; }
  TextEncoderBiGRUCo& text_encoder() const { return *text_; }

 private:
  T2MEvaluatorConfig cfg_;
  std::shared_ptr<MovementConvEncoder> movement_;
  std::shared_ptr<MotionEncoderBiGRUCo> motion_;
  std::shared_ptr<TextEncoderBiGRUCo> text_;
};

// The original matcher's ContrastiveLoss: d = ||x1 - x2 + 1e-6|| per row (F.pairwise_distance),
// loss = mean((1 - label) d^2 + label clamp(margin - d, min=0)^2). x1, x2 (B, E); label (B) with 0 for a
// matching pair and 1 for a mismatched one. -> 0-d.
Tensor contrastive_loss(const Tensor& x1, const Tensor& x2, const Tensor& label, float margin = 10.0f);

}  // namespace m23::nn
