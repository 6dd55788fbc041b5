#pragma once
// The Transformer layers of the Motion-2-to-3 denoisers (../shared/SPEC.md §3) and of the learned
// text encoders, as modules with the parameter names of torch.nn and of the published code
// (checkpoint keys map one-to-one):
//   MultiheadAttention       in_proj_weight (3D, D), in_proj_bias (3D), out_proj.weight (D, D),
//                            out_proj.bias (D); the fused kernel of nn/kernels/attention.h.
//   ViewAttention            the same parameters; attention across the V views of each
//                            (sample, token), the kernel of nn/kernels/view_attention.h.
//   TransformerDecoderLayer  torch.nn.TransformerDecoderLayer(norm_first=False, activation=gelu):
//                            self_attn, multihead_attn, linear1, linear2, norm1..3.
//   MVTransformerDecoderLayer  the peer's MVDecoderLayer: mv_norm, mv_attn, mv_linear, then the
//                            decoder layer; mv_linear starts at zero, so a fresh multi-view layer
//                            computes exactly what its 2D layer does.
//   TransformerEncoderLayer  torch.nn.TransformerEncoderLayer(norm_first=True, activation=gelu):
//                            self_attn, linear1, linear2, norm1, norm2 (the learned text encoders).
// Layout is batch-first: a sequence batch is (N, L, D); a multi-view batch is (B, V, L, D), whose
// (B*V, L, D) reshape is the sequence batch of its views (free: contiguous).
// Key-padding masks are fp32 (N, L): nonzero = ignore that key (torch's bool True).
//
// Dropout: where torch's layers apply it — after each block (dropout1..3), inside the FFN, and on
// the attention probabilities of self_attn and multihead_attn (torch's MultiheadAttention(dropout)).
// The view attention drops its attention probabilities with view_dropout in training (the published
// mv_attn is nn.MultiheadAttention(dropout=0.1); 0 = none, the fused kernel), and its block's output
// goes through mv_dropout. All masks of a layer come from its dropout Generator.
#include <cstdint>
#include <memory>

#include "nn/kernels/attention.h"
#include "nn/modules/layers.h"
#include "nn/modules/module.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn {

// torch.nn.MultiheadAttention(D, H, dropout, batch_first=True). Initialised as torch does:
// in_proj_weight xavier_uniform, biases 0, out_proj.weight as a Linear. In training mode the
// attention probabilities are dropped with probability `dropout` (masks from dropout_gen, required
// when dropout > 0); in eval mode never.
class MultiheadAttention : public Module {
 public:
  MultiheadAttention(int64_t dim, int64_t heads, Generator& gen, float dropout = 0.0f,
                     std::shared_ptr<Generator> dropout_gen = nullptr);
  // query_in (N, Lq, D), kv_in (N, Lk, D), key_padding_mask (N, Lk) or undefined -> (N, Lq, D).
  // Pass the same tensor as query_in and kv_in for self-attention (one fused QKV projection).
  Tensor forward(const Tensor& query_in, const Tensor& kv_in, const Tensor& key_padding_mask = Tensor());
  // Inference with a fixed memory (nn/kernels/attention.h): its keys and values projected once.
  AttentionMemory project_memory(const Tensor& kv_in, const Tensor& key_padding_mask = Tensor()) const;
  Tensor forward(const Tensor& query_in, const AttentionMemory& memory);

  int64_t dim() const { return dim_; }
  int64_t heads() const { return heads_; }
  const Tensor& in_proj_weight() const { return in_proj_weight_; }
  const Tensor& in_proj_bias() const { return in_proj_bias_; }
  Linear& out_proj() const { return *out_proj_; }
  float dropout() const { return dropout_; }

 private:
  int64_t dim_, heads_;
  float dropout_;
  std::shared_ptr<Generator> dropout_gen_;
  Tensor in_proj_weight_, in_proj_bias_;
  std::shared_ptr<Linear> out_proj_;  // parameters only: the fused kernel applies it
};

// Attention across the V views: for every (b, l), the V rows x[b, :, l, :] attend to each other
// (no mask). Parameters and initialisation as MultiheadAttention.
// In training mode with dropout > 0 the probabilities are dropped (view_attention_dropout); in
// eval mode, or with dropout 0, the fused kernel runs.
class ViewAttention : public Module {
 public:
  ViewAttention(int64_t dim, int64_t heads, Generator& gen, float dropout = 0.0f,
                std::shared_ptr<Generator> dropout_gen = nullptr);
  // x (B, V, L, D) -> (B, V, L, D)
  Tensor forward(const Tensor& x);

  int64_t dim() const { return dim_; }
  int64_t heads() const { return heads_; }
  const Tensor& in_proj_weight() const { return in_proj_weight_; }
  const Tensor& in_proj_bias() const { return in_proj_bias_; }
  Linear& out_proj() const { return *out_proj_; }
  float dropout() const { return dropout_; }

 private:
  int64_t dim_, heads_;
  float dropout_;
  std::shared_ptr<Generator> dropout_gen_;
  Tensor in_proj_weight_, in_proj_bias_;
  std::shared_ptr<Linear> out_proj_;
};

struct DecoderLayerConfig {
  int64_t dim = 512;
  int64_t heads = 4;
  int64_t ff = 1024;
  float dropout = 0.1f;
  float view_dropout = 0.0f;  // multi-view layers: the view attention's probability dropout
};

// Post-norm decoder layer (torch.nn.TransformerDecoderLayer, GELU):
//   x = norm1(x + dropout1(self_attn(x, x, tgt_pad)))
//   x = norm2(x + dropout2(multihead_attn(x, memory, mem_pad)))
//   x = norm3(x + dropout3(linear2(dropout(gelu(linear1(x))))))
// `dropout_gen` draws every dropout mask of the layer; it may be null when cfg.dropout == 0.
class TransformerDecoderLayer : public Module {
 public:
  TransformerDecoderLayer(const DecoderLayerConfig& cfg, Generator& gen,
                          std::shared_ptr<Generator> dropout_gen = nullptr);
  // x (N, L, D), memory (N, M, D), tgt_pad (N, L) or undefined, mem_pad (N, M) or undefined
  // -> (N, L, D)
  Tensor forward(const Tensor& x, const Tensor& memory, const Tensor& tgt_pad = Tensor(),
                 const Tensor& mem_pad = Tensor());
  // Inference with a fixed memory: project_memory(memory, mem_pad) once, then forward(x, it,
  // tgt_pad) as often as needed; bitwise forward(x, memory, tgt_pad, mem_pad).
  AttentionMemory project_memory(const Tensor& memory, const Tensor& mem_pad = Tensor()) const;
  Tensor forward(const Tensor& x, const AttentionMemory& memory, const Tensor& tgt_pad = Tensor());

  const DecoderLayerConfig& config() const { return cfg_; }

 protected:
  // For MVTransformerDecoderLayer: registers nothing, so that the subclass registers its mv_*
  // modules first (the peer's parameter order), then calls build().
  TransformerDecoderLayer(const DecoderLayerConfig& cfg, std::shared_ptr<Generator> dropout_gen,
                          const char* type);
  void build(Generator& gen);
  // The layer on (N, L, D), its cross-attention given as one of: memory + mem_pad, or a projected
  // memory (`projected` non-null).
  Tensor forward_impl(const Tensor& x, const Tensor& memory, const Tensor& tgt_pad, const Tensor& mem_pad,
                      const AttentionMemory* projected);

  DecoderLayerConfig cfg_;
  std::shared_ptr<Generator> dropout_gen_;
  std::shared_ptr<MultiheadAttention> self_attn_, multihead_attn_;
  std::shared_ptr<Linear> linear1_, linear2_;
  std::shared_ptr<LayerNorm> norm1_, norm2_, norm3_;
  std::shared_ptr<Dropout> dropout_, dropout1_, dropout2_, dropout3_;
};

// The multi-view decoder layer: a view-attention block first, then the decoder layer on each
// view's sequence:
//   x = x + mv_norm(mv_linear(mv_dropout(mv_attn(x))))        x (B, V, L, D)
//   x = TransformerDecoderLayer(x as (B*V, L, D), memory, tgt_pad, mem_pad)
// mv_linear is zero-initialised (weight and bias), as in the published code.
class MVTransformerDecoderLayer : public TransformerDecoderLayer {
 public:
  MVTransformerDecoderLayer(const DecoderLayerConfig& cfg, Generator& gen,
                            std::shared_ptr<Generator> dropout_gen = nullptr);
  // x (B, V, L, D), memory (B*V, M, D), tgt_pad (B*V, L) or undefined, mem_pad (B*V, M) or
  // undefined -> (B, V, L, D)
  Tensor forward(const Tensor& x, const Tensor& memory, const Tensor& tgt_pad = Tensor(),
                 const Tensor& mem_pad = Tensor());
  // With a projected memory (TransformerDecoderLayer::project_memory of the (B*V, M, D) memory).
  Tensor forward(const Tensor& x, const AttentionMemory& memory, const Tensor& tgt_pad = Tensor());

 private:
  Tensor view_block(const Tensor& x);  // x + mv_norm(mv_linear(mv_dropout(mv_attn(x))))
  std::shared_ptr<LayerNorm> mv_norm_;
  std::shared_ptr<ViewAttention> mv_attn_;
  std::shared_ptr<Linear> mv_linear_;
  std::shared_ptr<Dropout> mv_dropout_;
};

// Pre-norm encoder layer, torch.nn.TransformerEncoderLayer(D, H, ff, dropout, activation="gelu",
// batch_first=True, norm_first=True), with its parameter names:
//   x = x + dropout1(self_attn(norm1(x), key_padding_mask))
//   x = x + dropout2(linear2(dropout(gelu(linear1(norm2(x))))))
// (self_attn.in_proj_weight, self_attn.in_proj_bias, self_attn.out_proj.*, linear1.*, linear2.*,
// norm1.*, norm2.*). Padded query rows are computed but attend only to valid keys.
class TransformerEncoderLayer : public Module {
 public:
  TransformerEncoderLayer(const DecoderLayerConfig& cfg, Generator& gen,
                          std::shared_ptr<Generator> dropout_gen = nullptr);
  // x (N, L, D), key_padding_mask (N, L) or undefined -> (N, L, D)
  Tensor forward(const Tensor& x, const Tensor& key_padding_mask = Tensor());

 private:
  DecoderLayerConfig cfg_;
  std::shared_ptr<MultiheadAttention> self_attn_;
  std::shared_ptr<Linear> linear1_, linear2_;
  std::shared_ptr<LayerNorm> norm1_, norm2_;
  std::shared_ptr<Dropout> dropout_, dropout1_, dropout2_;
};

}  // namespace m23::nn
