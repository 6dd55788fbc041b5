#pragma once
// Basic layers with PyTorch's semantics, initialisation and parameter names (nn/modules/module.h):
//   Linear "weight" (out, in), "bias" (out); LayerNorm "weight", "bias" (D); Dropout; GELU; SiLU;
//   MLP (Sequential "0" Linear, "1" activation, "2" Linear); PositionalEncoding (sinusoidal, a
//   non-persistent buffer: no parameters); TimestepEmbedder ("time_embed.0.*", "time_embed.2.*");
//   Embedding "weight" (num, dim).
// Layers that initialise parameters take a Generator, so a seed fixes the whole model. Every
// forward checks its input's shape and names the layer and the shapes when it does not fit.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "nn/modules/module.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn {

// y = x @ weight^T + bias (torch.nn.Linear), initialised as nn.Linear.reset_parameters does.
class Linear : public UnaryModule {
 public:
  Linear(int64_t in_features, int64_t out_features, Generator& gen, bool bias = true);
  // x (..., in) -> (..., out)
  Tensor forward(const Tensor& x) override;

  int64_t in_features() const { return in_; }
  int64_t out_features() const { return out_; }
  const Tensor& weight() const { return weight_; }  // (out, in)
  const Tensor& bias() const { return bias_; }      // (out), or undefined without bias
  std::string describe() const;                     // "Linear(512 -> 44)"

 private:
  int64_t in_, out_;
  Tensor weight_, bias_;
};

// Normalises over the last dim with a learned affine map (torch.nn.LayerNorm(D, eps)), using the
// fused layer_norm op. weight 1, bias 0 at construction.
class LayerNorm : public UnaryModule {
 public:
  explicit LayerNorm(int64_t dim, float eps = 1e-5f);
  // x (..., D) -> (..., D)
  Tensor forward(const Tensor& x) override;

  int64_t dim() const { return dim_; }
  float eps() const { return eps_; }
  const Tensor& weight() const { return weight_; }  // (D)
  const Tensor& bias() const { return bias_; }      // (D)

 private:
  int64_t dim_;
  float eps_;
  Tensor weight_, bias_;
};

// Zeroes elements with probability p and scales the others by 1/(1-p) in training mode; the
// identity in eval mode or when p == 0. The masks come from `gen`, which the model shares among
// its dropouts (one stream, so two dropouts never draw the same mask); it is required when p > 0.
class Dropout : public UnaryModule {
 public:
  explicit Dropout(float p, std::shared_ptr<Generator> gen = nullptr);
  // x (any shape) -> same shape
  Tensor forward(const Tensor& x) override;

  float p() const { return p_; }
  const std::shared_ptr<Generator>& generator() const { return gen_; }
  void set_generator(std::shared_ptr<Generator> gen);

 private:
  float p_;
  std::shared_ptr<Generator> gen_;
};

// x * Phi(x), the exact erf form (torch's default nn.GELU()).
class GELU : public UnaryModule {
 public:
  GELU() : UnaryModule("GELU") {}
  Tensor forward(const Tensor& x) override;  // any shape
};

// x * sigmoid(x) (torch.nn.SiLU).
class SiLU : public UnaryModule {
 public:
  SiLU() : UnaryModule("SiLU") {}
  Tensor forward(const Tensor& x) override;  // any shape
};

// x > 0 ? x : negative_slope * x (torch.nn.LeakyReLU).
class LeakyReLU : public UnaryModule {
 public:
  explicit LeakyReLU(float negative_slope = 0.01f) : UnaryModule("LeakyReLU"), slope_(negative_slope) {}
  Tensor forward(const Tensor& x) override;  // any shape
  float negative_slope() const { return slope_; }

 private:
  float slope_;
};

enum class Activation { GELU, SiLU };

// Linear(in -> hidden), activation, Linear(hidden -> out), registered as torch.nn.Sequential
// does: "0.weight", "0.bias", "2.weight", "2.bias" (the activation "1" has no parameters).
class MLP : public Sequential {
 public:
  MLP(int64_t in, int64_t hidden, int64_t out, Generator& gen, Activation act = Activation::GELU);
  // x (..., in) -> (..., out): Sequential::forward.
  Linear& fc1() const { return *fc1_; }
  Linear& fc2() const { return *fc2_; }

 private:
  std::shared_ptr<Linear> fc1_, fc2_;
};

// torch.nn.Embedding: "weight" (num, dim), initialised N(0, std) (torch uses std 1; CLIP's token
// embedding 0.02).
class Embedding : public Module {
 public:
  Embedding(int64_t num, int64_t dim, Generator& gen, float std = 1.0f);
  // ids (n) each in [0, num) -> (n, dim); the gradient scatters back into the picked rows.
  Tensor forward(const std::vector<int64_t>& ids);
  const Tensor& weight() const { return weight_; }

 private:
  int64_t num_;
  Tensor weight_;
};

// Sinusoidal positional encoding of the Transformer (as MDM and ../shared/peer/torch_m23.py build
// it, in float32): for position p < max_len and i < D/2,
//   div_i = exp(2i * (-ln(10000) / D)),  pe[p, 2i] = sin(p * div_i),  pe[p, 2i+1] = cos(p * div_i).
// pe is a constant buffer (not a parameter, not saved in checkpoints). D must be even.
class PositionalEncoding : public Module {
 public:
  PositionalEncoding(int64_t dim, int64_t max_len = 5000, float dropout = 0.1f,
                     std::shared_ptr<Generator> gen = nullptr);
  // x (L, ..., D), sequence first, L <= max_len -> dropout(x + pe[:L]) with pe[:L] broadcast over
  // the middle dims.
  Tensor forward(const Tensor& x);
  Tensor operator()(const Tensor& x) { return forward(x); }
  // pe[t] for each t in [0, max_len): (n, D), no gradient.
  Tensor rows(std::span<const int64_t> t) const;

  const Tensor& pe() const { return pe_; }  // (max_len, D)
  // Replaces the table by one a checkpoint carries as its state (the published code's buffer, which
  // torch computed in float32 and differs from this table's rounding by up to ~4e-4 at far
  // positions): `table` (max_len, D), or (max_len, 1, D) as torch stores it. It must be the
  // sinusoidal table to within `tolerance` (so a buffer of other sizes or order is refused).
  void set_pe(const Tensor& table, double tolerance = 1e-3);
  int64_t dim() const { return dim_; }
  int64_t max_len() const { return max_len_; }
  Dropout& dropout() const { return *dropout_; }

 private:
  int64_t dim_, max_len_;
  Tensor pe_;
  std::shared_ptr<Dropout> dropout_;
};

// The diffusion-step embedding of MDM: time_embed(pe[t]) with time_embed = Linear(D, D), SiLU,
// Linear(D, D) ("time_embed.0.weight", ..., "time_embed.2.bias"). pe is the model's positional
// encoding (shared, not a child: it has no parameters).
class TimestepEmbedder : public Module {
 public:
  TimestepEmbedder(int64_t dim, std::shared_ptr<const PositionalEncoding> pe, Generator& gen);
  // t (B) diffusion steps in [0, max_len) -> (B, D)
  Tensor forward(std::span<const int64_t> t);
  Tensor operator()(std::span<const int64_t> t) { return forward(t); }
  MLP& time_embed() const { return *time_embed_; }

 private:
  int64_t dim_;
  std::shared_ptr<const PositionalEncoding> pe_;
  std::shared_ptr<MLP> time_embed_;
};

}  // namespace m23::nn
