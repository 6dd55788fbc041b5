#include "nn/models/text_encoder.h"

#include <algorithm>
#include <string>
#include <utility>

#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::nn {

// ---- TextMemory ----

Tensor padding_mask(const std::vector<int64_t>& lengths, int64_t M) {
  M23_CHECK(M >= 0, "padding_mask: M must be >= 0, got {}", M);
  const int64_t B = static_cast<int64_t>(lengths.size());
  std::vector<float> mask(static_cast<size_t>(B * M), 0.0f);
  for (int64_t b = 0; b < B; ++b) {
    const int64_t len = lengths[static_cast<size_t>(b)];
    M23_CHECK(len >= 0 && len <= M, "padding_mask: lengths[{}] = {} outside [0, {}]", b, len, M);
    for (int64_t m = len; m < M; ++m) mask[static_cast<size_t>(b * M + m)] = 1.0f;
  }
  return Tensor::from_vector({B, M}, mask);
}

Tensor TextMemory::padding_mask() const {
  M23_CHECK(tokens.defined() && tokens.ndim() == 3, "TextMemory::padding_mask: tokens must be (B, M, D)");
  M23_CHECK(tokens.size(0) == static_cast<int64_t>(lengths.size()),
            "TextMemory::padding_mask: {} lengths for tokens {}", lengths.size(), tokens.shape().str());
  return nn::padding_mask(lengths, tokens.size(1));
}

TextEncoder::TextEncoder(std::string type, int64_t dim, int64_t max_tokens)
    : Module(std::move(type)), dim_(dim), max_tokens_(max_tokens) {
  M23_CHECK(dim > 0 && max_tokens >= 2, "{}: dim must be > 0 and max_tokens >= 2, got dim={} max_tokens={}",
            type_name(), dim, max_tokens);
}

// ---- TransformerTextEncoder ----

TransformerTextEncoder::TransformerTextEncoder(const char* type, text::Vocabulary vocab,
                                               const TextEncoderConfig& cfg,
                                               std::shared_ptr<Generator> dropout_gen)
    : TextEncoder(type, cfg.dim, cfg.max_tokens),
      vocab_(std::move(vocab)),
      cfg_(cfg),
      dropout_gen_(std::move(dropout_gen)) {
  M23_CHECK(cfg_.layers >= 0, "{}: layers must be >= 0, got {}", type, cfg_.layers);
  M23_CHECK(cfg_.dropout >= 0.0f && cfg_.dropout < 1.0f, "{}: dropout must be in [0, 1), got {}", type,
            cfg_.dropout);
  M23_CHECK(cfg_.dropout == 0.0f || dropout_gen_, "{}: dropout {} needs a dropout Generator", type,
            cfg_.dropout);
}

void TransformerTextEncoder::build(Generator& gen) {
  Tensor pos = randn({cfg_.max_tokens, cfg_.dim}, gen);
  {
    NoGradGuard ng;
    pos = mul(pos, 0.01f).contiguous();
  }
  positional_ = register_parameter("positional_embedding", pos.detach());
  auto layers = register_module("layers", std::make_shared<Module>("ModuleList"));
  const DecoderLayerConfig lc{cfg_.dim, cfg_.heads, cfg_.ff, cfg_.dropout};
  for (int64_t i = 0; i < cfg_.layers; ++i)
    layers_.push_back(layers->register_module(
        std::to_string(i), std::make_shared<TransformerEncoderLayer>(lc, gen, dropout_gen_)));
  ln_final_ = register_module("ln_final", std::make_shared<LayerNorm>(cfg_.dim));
  emb_dropout_ = register_module("dropout", std::make_shared<Dropout>(cfg_.dropout, dropout_gen_));
}

TextMemory TransformerTextEncoder::forward_ids(const std::vector<int64_t>& ids,
                                               const std::vector<int64_t>& lengths) {
  const char* type = type_name().c_str();
  const int64_t B = static_cast<int64_t>(lengths.size());
  M23_CHECK(B >= 1, "{}: no captions", type);
  M23_CHECK(static_cast<int64_t>(ids.size()) % B == 0, "{}: {} ids for {} captions", type, ids.size(), B);
  const int64_t M = static_cast<int64_t>(ids.size()) / B;
  M23_CHECK(M >= 1 && M <= cfg_.max_tokens, "{}: {} tokens per caption, expected 1..{}", type, M,
            cfg_.max_tokens);
  for (int64_t b = 0; b < B; ++b)
    M23_CHECK(lengths[static_cast<size_t>(b)] >= 1 && lengths[static_cast<size_t>(b)] <= M,
              "{}: lengths[{}] = {} outside [1, {}]", type, b, lengths[static_cast<size_t>(b)], M);
  for (size_t i = 0; i < ids.size(); ++i)
    M23_CHECK(ids[i] >= 0 && ids[i] < vocab_.size(), "{}: id {} (position {}) outside the vocabulary [0, {})",
              type, ids[i], i, vocab_.size());
  const int64_t D = cfg_.dim;
  Tensor x = embed(ids).reshape({B, M, D}) + positional_.slice(0, 0, M);
  x = emb_dropout_->forward(x);
  const Tensor mask = padding_mask(lengths, M);
  for (const auto& layer : layers_) x = layer->forward(x, mask);
  x = ln_final_->forward(x);
  // Padded rows exactly 0 (they never reach a valid row: every attention masks them as keys).
  const Tensor keep = (1.0f - mask).reshape({B, M, 1});
  return {x * keep, lengths};
}

TextMemory TransformerTextEncoder::encode(const std::vector<std::string>& captions) {
  M23_CHECK(!captions.empty(), "{}: encode needs at least one caption", type_name());
  std::vector<text::EncodedCaption> enc;
  enc.reserve(captions.size());
  int64_t M = 1;
  for (const std::string& c : captions) {
    enc.push_back(vocab_.encode(c, cfg_.max_tokens));
    M = std::max(M, enc.back().length);
  }
  std::vector<int64_t> ids(captions.size() * static_cast<size_t>(M), text::Vocabulary::kPad), lengths;
  for (size_t b = 0; b < enc.size(); ++b) {
    std::copy(enc[b].ids.begin(), enc[b].ids.end(), ids.begin() + static_cast<std::ptrdiff_t>(b * M));
    lengths.push_back(enc[b].length);
  }
  return forward_ids(ids, lengths);
}

// ---- LearnedTextEncoder ----

LearnedTextEncoder::LearnedTextEncoder(text::Vocabulary vocab, const TextEncoderConfig& cfg, Generator& gen,
                                       std::shared_ptr<Generator> dropout_gen)
    : TransformerTextEncoder("LearnedTextEncoder", std::move(vocab), cfg, std::move(dropout_gen)) {
  token_embedding_ = register_module("token_embedding",
                                     std::make_shared<Embedding>(vocabulary().size(), cfg.dim, gen, 0.02f));
  build(gen);
}

Tensor LearnedTextEncoder::embed(const std::vector<int64_t>& ids) { return token_embedding_->forward(ids); }

}  // namespace m23::nn
