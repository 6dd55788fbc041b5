#pragma once
// A word vocabulary for the text encoders: ids for the tokens of text::tokenize, built from a
// dataset's captions.
//
// Ids: 0 <pad>, 1 <unk>, 2 <sos>, 3 <eos>, then the words by descending count, ties by byte
// order of the word (so the same captions always give the same ids, whatever their order).
// Every caption encodes as <sos> words... <eos>: the empty caption (the null condition of
// classifier-free guidance, SPEC §3) is [<sos>, <eos>] of length 2, never an all-padding row
// that attention could not normalise over.
#include <cstdint>
#include <filesystem>
#include <istream>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace m23::text {

struct EncodedCaption {
  std::vector<int64_t> ids;  // (length) token ids, <sos> first and <eos> last; no padding
  int64_t length = 0;        // == ids.size(), 2 <= length <= max_len
};

class Vocabulary {
 public:
  static constexpr int64_t kPad = 0, kUnk = 1, kSos = 2, kEos = 3;
  static constexpr int64_t kMaxTokens = 77;  // CLIP's context length, the memory size of SPEC §3

  // Only the four special tokens.
  Vocabulary();
  // The words of text::tokenize over `captions` that occur at least `min_count` (>= 1) times.
  static Vocabulary build(const std::vector<std::string>& captions, int64_t min_count = 1);

  // Number of tokens including the 4 special ones.
  int64_t size() const { return static_cast<int64_t>(tokens_.size()); }
  // The id of a token (exact, already lower-case), or kUnk.
  int64_t id(std::string_view token) const;
  // The token of an id; throws m23::Error when out of range.
  const std::string& token(int64_t id) const;
  const std::vector<std::string>& tokens() const { return tokens_; }

  // <sos> ids of tokenize(caption) <eos>, unknown words -> <unk>. When there are more than
  // max_len - 2 words, the first max_len - 2 are kept and <eos> stays last. max_len >= 2.
  EncodedCaption encode(std::string_view caption, int64_t max_len = kMaxTokens) const;

  // What encode() does to a caption's words, for a tool to say so: the words it reads as <unk>
  // (each once, in order of appearance), the number of words, and how many past max_len - 2 it drops.
  struct Coverage {
    std::vector<std::string> unknown;
    int64_t words = 0, dropped = 0;
  };
  Coverage coverage(std::string_view caption, int64_t max_len = kMaxTokens) const;

  // Text file: the header line "m23-vocabulary 1", then one token per line in id order (the four
  // special tokens first). Written atomically.
  void save(const std::filesystem::path& path) const;
  // Reads save()'s format; errors name file:line (bad header, empty line, a token with
  // whitespace, duplicates, missing or misplaced special tokens).
  static Vocabulary load(const std::filesystem::path& path);
  // The same format in memory (e.g. a checkpoint's metadata); errors name `source`:line.
  std::string to_text() const;
  static Vocabulary from_text(const std::string& text, const std::string& source);

  bool operator==(const Vocabulary& other) const { return tokens_ == other.tokens_; }

 private:
  static Vocabulary read(std::istream& in, const std::string& name);
  void add(std::string token);
  std::vector<std::string> tokens_;
  std::unordered_map<std::string, int64_t> ids_;
};

}  // namespace m23::text
