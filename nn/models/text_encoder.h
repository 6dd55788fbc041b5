#pragma once
// Text encoders: captions -> the token memory the denoiser cross-attends to (../shared/SPEC.md §3;
// the published code uses CLIP ViT-B/32's 77x512 token features, then the model's own
// Linear(512 -> 512), which is the denoiser's, not the encoder's). The null condition of
// classifier-free guidance is the empty caption "".
//
//   TextEncoder         the interface (a CLIP encoder would implement it too: D 512, M 77).
//   LearnedTextEncoder  the default: token embedding + learned positional embedding + pre-norm
//                       Transformer encoder layers + final LayerNorm, trained with the denoiser.
//   GloveTextEncoder    (nn/models/word_vectors.h) fixed GloVe word vectors under a learned projection.
// Their Embedding and TransformerEncoderLayer are generic modules (nn/modules/layers.h,
// nn/modules/transformer.h).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "nn/modules/layers.h"
#include "nn/modules/module.h"
#include "nn/modules/transformer.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"
#include "text/vocabulary.h"

namespace m23::nn {

// What every TextEncoder returns for B captions:
//   tokens  (B, M, D) f32, part of the autograd graph when the encoder has trainable parameters;
//           D == dim(); M <= max_tokens() and M >= every length (the learned encoders use
//           M = max(lengths); a CLIP encoder may always return M = 77);
//           rows m >= lengths[b] are padding and are exactly 0.
//   lengths (B), 1 <= lengths[b] <= M: the valid tokens of caption b (its first lengths[b] rows).
//           The empty caption has length >= 1 (the learned encoders: <sos> <eos>, length 2), so no
//           row of the memory is entirely masked.
struct TextMemory {
  Tensor tokens;
  std::vector<int64_t> lengths;

  // (B, M) fp32, 1 = padding (row m >= lengths[b]), 0 = valid: the key-padding mask of
  // nn/modules/transformer.h for cross-attention to this memory.
  Tensor padding_mask() const;
};

// (B, M) fp32 key-padding mask for the lengths: 1 where m >= lengths[b]. Each length in [0, M].
Tensor padding_mask(const std::vector<int64_t>& lengths, int64_t M);

class TextEncoder : public Module {
 public:
  TextEncoder(std::string type, int64_t dim, int64_t max_tokens);
  // captions (B >= 1) -> TextMemory (see above). Each caption is truncated to max_tokens().
  virtual TextMemory encode(const std::vector<std::string>& captions) = 0;
  int64_t dim() const { return dim_; }
  int64_t max_tokens() const { return max_tokens_; }

 private:
  int64_t dim_, max_tokens_;
};

struct TextEncoderConfig {
  int64_t dim = 512;
  int64_t heads = 8;
  int64_t ff = 2048;
  int64_t layers = 2;  // 0 = embeddings + final LayerNorm only
  int64_t max_tokens = text::Vocabulary::kMaxTokens;
  float dropout = 0.1f;  // on the embeddings and inside each layer (as torch's layers); 0 = none
};

// The part the learned and GloVe encoders share: embeddings (B*M, D) from a subclass, then
//   x = dropout(embed + positional_embedding[:M]); x = layers(x, mask); x = ln_final(x); padded
//   rows set to 0.
// Subclasses register their embedding modules first, then call build() (parameter order:
// embedding, positional_embedding, layers.0.*, ..., ln_final.*).
class TransformerTextEncoder : public TextEncoder {
 public:
  // The vocabulary's ids of the captions, padded with <pad> to the longest (B*M ids row-major)
  // -> the memory. Exposed so tests can change padded ids; lengths[b] in [1, M], M <= max_tokens.
  TextMemory forward_ids(const std::vector<int64_t>& ids, const std::vector<int64_t>& lengths);
  TextMemory encode(const std::vector<std::string>& captions) override;

  const text::Vocabulary& vocabulary() const { return vocab_; }
  const TextEncoderConfig& config() const { return cfg_; }
  const Tensor& positional_embedding() const { return positional_; }  // (max_tokens, D)
  size_t num_layers() const { return layers_.size(); }

 protected:
  TransformerTextEncoder(const char* type, text::Vocabulary vocab, const TextEncoderConfig& cfg,
                         std::shared_ptr<Generator> dropout_gen);
  void build(Generator& gen);
  // ids (n) valid vocabulary ids -> (n, D) token embeddings.
  virtual Tensor embed(const std::vector<int64_t>& ids) = 0;

 private:
  text::Vocabulary vocab_;
  TextEncoderConfig cfg_;
  std::shared_ptr<Generator> dropout_gen_;
  Tensor positional_;
  std::vector<std::shared_ptr<TransformerEncoderLayer>> layers_;
  std::shared_ptr<LayerNorm> ln_final_;
  std::shared_ptr<Dropout> emb_dropout_;
};

// The default encoder: "token_embedding.weight" (V, D) ~ N(0, 0.02) and "positional_embedding"
// (max_tokens, D) ~ N(0, 0.01) (CLIP's initialisation), cfg.layers TransformerEncoderLayers
// ("layers.i.*"), "ln_final". Everything is trainable; train it jointly with the denoiser.
// `dropout_gen` draws the dropout masks (required when cfg.dropout > 0).
class LearnedTextEncoder : public TransformerTextEncoder {
 public:
  LearnedTextEncoder(text::Vocabulary vocab, const TextEncoderConfig& cfg, Generator& gen,
                     std::shared_ptr<Generator> dropout_gen = nullptr);
  Embedding& token_embedding() const { return *token_embedding_; }

 protected:
  Tensor embed(const std::vector<int64_t>& ids) override;

 private:
  std::shared_ptr<Embedding> token_embedding_;
};

}  // namespace m23::nn
