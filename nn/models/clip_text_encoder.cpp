#include "nn/models/clip_text_encoder.h"

#include <cstring>

#include "tensor/autograd.h"
#include "tensor/error.h"

namespace m23::nn {

ClipTextEncoder::ClipTextEncoder(std::shared_ptr<const ClipTextModel> model,
                                 std::shared_ptr<const text::ClipTokenizer> tokenizer, Output output)
    : TextEncoder(output == Output::Tokens ? "ClipTextEncoder" : "ClipTextEncoder(pooled)",
                  output == Output::Tokens ? model->config().width : model->config().embed_dim,
                  output == Output::Tokens ? model->config().context : 2),
      model_(std::move(model)),
      tokenizer_(std::move(tokenizer)),
      output_(output) {
  M23_CHECK(output == Output::Tokens || model_->config().embed_dim > 0,
            "ClipTextEncoder: the pooled feature needs text_projection, which these weights lack");
  M23_CHECK(model_->config().vocab == text::ClipTokenizer::kVocab,
            "ClipTextEncoder: the weights have a vocabulary of {}, CLIP's tokenizer {}",
            model_->config().vocab, text::ClipTokenizer::kVocab);
}

int64_t ClipTextEncoder::token_count(const std::string& caption) const {
  return static_cast<int64_t>(tokenizer_->encode(caption).size()) + 2;
}

int64_t ClipTextEncoder::context() const { return model_->config().context; }

TextMemory ClipTextEncoder::encode(const std::vector<std::string>& captions) {
  M23_CHECK(!captions.empty(), "ClipTextEncoder::encode: no captions");
  const int64_t T = model_->config().context, D = dim();
  std::lock_guard<std::mutex> lock(mutex_);
  // Encode the captions not seen yet, in one batch.
  std::vector<std::string> fresh;
  for (const std::string& c : captions)
    if (!cache_.count(c) && std::find(fresh.begin(), fresh.end(), c) == fresh.end()) fresh.push_back(c);
  if (!fresh.empty()) {
    std::vector<int64_t> ids;
    std::vector<int64_t> counts;
    for (const std::string& c : fresh) {
      const std::vector<int64_t> row = tokenizer_->tokenize(c, true, static_cast<int>(T), "caption");
      const auto end = std::find(row.begin(), row.end(), text::ClipTokenizer::kEndOfText);
      counts.push_back(end - row.begin() + 1);
      ids.insert(ids.end(), row.begin(), row.end());
    }
    const ClipTextModel::Output out = model_->forward(ids, static_cast<int64_t>(fresh.size()));
    const Tensor src = (output_ == Output::Tokens ? out.hidden : out.pooled).contiguous();
    for (size_t b = 0; b < fresh.size(); ++b) {
      Entry e;
      e.n = output_ == Output::Tokens ? counts[b] : 1;
      const float* p = src.data() + static_cast<int64_t>(b) * (output_ == Output::Tokens ? T * D : D);
      e.rows.assign(p, p + e.n * D);
      cache_.emplace(fresh[b], std::move(e));
    }
  }
  int64_t M = 1;
  for (const std::string& c : captions) M = std::max(M, cache_.at(c).n);
  const auto B = static_cast<int64_t>(captions.size());
  TextMemory mem;
  mem.tokens = Tensor::zeros({B, M, D});
  for (int64_t b = 0; b < B; ++b) {
    const Entry& e = cache_.at(captions[static_cast<size_t>(b)]);
    std::memcpy(mem.tokens.data() + b * M * D, e.rows.data(), e.rows.size() * sizeof(float));
    mem.lengths.push_back(e.n);
  }
  return mem;
}

bool parse_clip_spec(const std::string& spec, std::string* weights, ClipTextEncoder::Output* output) {
  if (!spec.starts_with("clip")) return false;
  ClipTextEncoder::Output o;
  std::string rest;
  if (spec.starts_with("clip:")) {
    o = ClipTextEncoder::Output::Tokens;
    rest = spec.substr(5);
  } else if (spec.starts_with("clip-pooled:")) {
    o = ClipTextEncoder::Output::Pooled;
    rest = spec.substr(12);
  } else {
    throw Error("text encoder '" + spec +
                "': write clip:WEIGHTS (the 77 token features) or clip-pooled:WEIGHTS "
                "(the pooled feature)");
  }
  M23_CHECK(!rest.empty(), "text encoder '{}': no weights file after the ':'", spec);
  if (weights) *weights = rest;
  if (output) *output = o;
  return true;
}

std::string clip_spec(ClipTextEncoder::Output output, const std::string& weights) {
  return (output == ClipTextEncoder::Output::Tokens ? "clip:" : "clip-pooled:") + weights;
}

std::shared_ptr<const ClipTextModel> shared_clip_model(const std::string& weights) {
  static std::mutex m;
  static std::map<std::string, std::shared_ptr<const ClipTextModel>> loaded;
  std::lock_guard<std::mutex> lock(m);
  auto& slot = loaded[weights];
  if (!slot) slot = ClipTextModel::load(weights);
  return slot;
}

}  // namespace m23::nn
