// m23-data clip-tokenize --vocab bpe_simple_vocab_16e6.txt.gz --text-file F -o ids.npy [--truncate]
//   Every line of F through CLIP's tokenizer (text/clip_tokenizer.h), as openai/CLIP's clip.tokenize
//   gives them: an (N, 77) int64 array, [49406] + ids + [49407], padded with 0. A caption longer than
//   77 ids is an error naming its line, unless --truncate (the first 76 ids, then end-of-text).
#include <fmt/format.h>

#include <memory>
#include <string>

#include "apps/data/command.h"
#include "tensor/error.h"
#include "tensor/io_common.h"
#include "tensor/io_npy.h"
#include "text/clip_tokenizer.h"

namespace {

struct ClipTokenizeArgs {
  std::string vocab, text_file, out;
  bool truncate = false;
  int context = m23::text::ClipTokenizer::kContext;
};

void run_clip_tokenize(const ClipTokenizeArgs& a) {
  using namespace m23;
  const text::ClipTokenizer tok(a.vocab);
  const std::string all = read_text_file_bounded(a.text_file, "clip-tokenize");
  std::vector<int64_t> ids;
  int64_t lines = 0, cut = 0;
  size_t pos = 0;
  while (pos < all.size()) {
    size_t end = all.find('\n', pos);
    if (end == std::string::npos) end = all.size();
    const std::string_view line(all.data() + pos, end - pos);
    pos = end + 1;
    ++lines;
    const std::string what = fmt::format("clip-tokenize: {}: line {}", a.text_file, lines);
    bool was_cut = false;
    const std::vector<int64_t> row = tok.tokenize(line, a.truncate, a.context, what, &was_cut);
    cut += was_cut ? 1 : 0;
    ids.insert(ids.end(), row.begin(), row.end());
  }
  M23_CHECK(lines > 0, "clip-tokenize: {}: no lines", a.text_file);
  write_npy(a.out, HostArray::from_values<int64_t>({lines, a.context}, ids));
  fmt::print("clip-tokenize: {} lines of {} -> {} ({} x {} int64){}\n", lines, a.text_file, a.out, lines,
             a.context, cut ? fmt::format(", {} truncated", cut) : "");
}

const m23::data_cli::Registrar kClipTokenize(
    "clip-tokenize", "captions (one per line) -> CLIP token ids (N, 77) int64 .npy", [](CLI::App& sub) {
      auto a = std::make_shared<ClipTokenizeArgs>();
      sub.add_option(
             "--vocab", a->vocab,
             "CLIP's bpe_simple_vocab_16e6.txt.gz (../shared/data/clip/), or a directory with Hugging "
             "Face's vocab.json and merges.txt")
          ->required();
      sub.add_option("--text-file", a->text_file,
                     "UTF-8 text, one caption per line ('\\n'; an empty line is a caption)")
          ->required();
      sub.add_option("-o,--output", a->out,
                     "ids .npy to write, (N, context) int64, padded with 0 (atomically)")
          ->required();
      sub.add_flag("--truncate", a->truncate,
                   "cut a caption longer than the context to its first context-1 ids and end-of-text, as "
                   "clip.tokenize(truncate=True); without it such a caption is an error naming its line");
      sub.add_option("--context", a->context, "context length (CLIP: 77)")->check(CLI::Range(2, 4096));
      sub.callback([a] { run_clip_tokenize(*a); });
    });

}  // namespace
