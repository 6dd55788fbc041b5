#pragma once
// A TextEncoder (nn/models/text_encoder.h) over CLIP: captions tokenized by text/clip_tokenizer.h
// (cut to the context as the published code's tokenizer does: start-of-text, the first 75 ids,
// end-of-text), encoded by the frozen ClipTextModel (nn/models/clip_text.h), as either
//   Tokens  the last hidden state (B, n, W), n = the longest caption's token count with start- and
//           end-of-text; rows past a caption's own count are 0 and masked (Motion-2-to-3: the
//           77 x 512 memory, attending to positions 0 .. n-1);
//   Pooled  the projected end-of-text feature as one token (B, 1, E) (MDM).
// Each caption is encoded once and cached, so a training run pays for its captions once.
// The CLIP weights are not parameters of this module: it is frozen, and checkpoints that hold it
// store nothing of it (the weights are read again from their file).
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "nn/models/clip_text.h"
#include "nn/models/text_encoder.h"
#include "text/clip_tokenizer.h"

namespace m23::nn {

class ClipTextEncoder : public TextEncoder {
 public:
  enum class Output { Tokens, Pooled };
  ClipTextEncoder(std::shared_ptr<const ClipTextModel> model,
                  std::shared_ptr<const text::ClipTokenizer> tokenizer, Output output);
  TextMemory encode(const std::vector<std::string>& captions) override;

  Output output() const { return output_; }
  // The ids CLIP's tokenizer gives `caption` (start- and end-of-text included), before the cut to
  // the context: more than context() means encode() reads a truncated caption.
  int64_t token_count(const std::string& caption) const;
  int64_t context() const;
  const ClipTextModel& model() const { return *model_; }
  size_t cached() const { return cache_.size(); }

 private:
  std::shared_ptr<const ClipTextModel> model_;
  std::shared_ptr<const text::ClipTokenizer> tokenizer_;
  Output output_;
  struct Entry {
    std::vector<float> rows;  // n x dim
    int64_t n = 0;
  };
  std::map<std::string, Entry> cache_;
  std::mutex mutex_;
};

// "clip:WEIGHTS" (Tokens) or "clip-pooled:WEIGHTS" (Pooled); true if `spec` is one of them, with its
// parts. Anything else starting with "clip" is an error naming it.
bool parse_clip_spec(const std::string& spec, std::string* weights, ClipTextEncoder::Output* output);
// The spec of `output` on `weights` (parse_clip_spec's inverse).
std::string clip_spec(ClipTextEncoder::Output output, const std::string& weights);

// The CLIP model of a weights file, loaded once per process and shared (it is frozen).
std::shared_ptr<const ClipTextModel> shared_clip_model(const std::string& weights);

}  // namespace m23::nn
