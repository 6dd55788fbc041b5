#pragma once
// CLIP's byte-pair-encoding tokenizer (openai/CLIP's simple_tokenizer; the facts of its use are in
// ../shared/data/clip/README.md), from its vocabulary file bpe_simple_vocab_16e6.txt.gz:
//
//   clean    ftfy's fix_text for text that is not mojibake (below), HTML references unescaped twice
//            (Python's html.unescape, text/html_unescape.h), stripped, runs of white space made one
//            space, lower-cased (full Unicode case mapping, ICU's root locale: "İ" -> "i̇", a final
//            sigma -> "ς", as Python's str.lower);
//   split    <|startoftext|> | <|endoftext|> | 's 't 're 've 'm 'll 'd | a run of letters (\p{L}) |
//            one digit (\p{N}) | a run of anything else but white space;
//   encode   each piece's UTF-8 bytes as GPT-2's byte symbols, "</w>" on the last, merged by rank
//            (the first 48,894 merges) until no pair merges; ids: 256 bytes, 256 bytes + "</w>",
//            one per merge, then <|startoftext|> = 49406 and <|endoftext|> = 49407.
//
// fix_text's steps done here, in its order: terminal escape sequences removed, C1 controls read as
// Windows-1252, Latin ligatures split (ﬁ -> fi), full-width forms made half-width (Ａ -> A, the
// ideographic space -> space), curly quotes straightened, line breaks made "\n", control characters
// removed, NFC. Not done: fix_encoding's mojibake repair (text decoded with the wrong codec, e.g.
// "Ã©" for "é") and ftfy's own HTML pass, so such input may tokenize differently from
// openai/CLIP's.
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace m23::text {

class ClipTokenizer {
 public:
  static constexpr int kContext = 77;
  static constexpr int kVocab = 49408;
  static constexpr int64_t kStartOfText = 49406;
  static constexpr int64_t kEndOfText = 49407;

  // bpe_simple_vocab_16e6.txt.gz (gzip, or the same text uncompressed), or Hugging Face's files
  // (openai/clip-vit-base-patch32): a directory holding vocab.json and merges.txt, or the path of
  // either (the other beside it). Errors name the file.
  explicit ClipTokenizer(const std::filesystem::path& vocab);
  // Hugging Face's pair: merges.txt is the same text as OpenAI's file (a version line, then the
  // merges), and vocab.json must map every symbol to the id OpenAI's construction gives it (256
  // bytes, 256 bytes + "</w>", one per merge, then the two specials): a file that maps any symbol
  // otherwise, or has entries more or fewer, is refused naming the first such entry.
  static ClipTokenizer from_hf(std::string_view vocab_json, std::string_view merges_txt,
                               std::string_view source);
  // The merges text itself (the file's content after gunzip): "#version..." then "a b" lines.
  static ClipTokenizer from_merges(std::string_view text, std::string_view source);

  // The cleaned text (UTF-8). `text` must be UTF-8 (an m23::Error otherwise).
  static std::string clean(std::string_view text);
  // The pieces the split pattern cuts the cleaned text into.
  static std::vector<std::string> split(std::string_view cleaned);
  // The ids of `text`, without start- and end-of-text.
  std::vector<int64_t> encode(std::string_view text) const;
  // [start] + ids + [end], padded with 0 to `context` (openai/CLIP's clip.tokenize). Longer: an
  // m23::Error naming `what` and the count, unless `truncate` (the first context-1 ids, then end;
  // *truncated, if given, says whether it cut).
  std::vector<int64_t> tokenize(std::string_view text, bool truncate = false, int context = kContext,
                                std::string_view what = "caption", bool* truncated = nullptr) const;
  // The token's text (byte symbols, "</w>" kept), for messages and tests.
  const std::string& token(int64_t id) const;

 private:
  ClipTokenizer() = default;
  std::vector<std::string> vocab_;                // id -> symbol text (UTF-8 of the byte symbols)
  std::unordered_map<uint64_t, int32_t> rank_;    // (left id, right id) -> merge rank
  std::unordered_map<uint64_t, int32_t> merged_;  // (left id, right id) -> the merged symbol's id
  std::vector<int32_t> byte_id_;                  // byte -> id of its symbol (256 entries)

  std::vector<int64_t> bpe(std::string_view piece) const;
};

}  // namespace m23::text
