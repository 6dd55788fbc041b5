// CLIP's BPE tokenizer (text/clip_tokenizer.h) against a reference written in Python with Python's
// own Unicode machinery (tests/fixtures/text/gen_clip_fixtures.py): 3,072 captions, their cleaned
// text and ids; the HTML unescaping against Python's rules; errors. Needs CLIP's vocabulary from
// ../shared/data/clip (skipped without it).
#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/skip.h"
#include "tests/test_util.h"
#include "text/clip_tokenizer.h"
#include "text/html_unescape.h"

namespace {

namespace fs = std::filesystem;
using m23::text::ClipTokenizer;

fs::path vocab_path() { return fs::path(M23_SHARED_DIR) / "data" / "clip" / "bpe_simple_vocab_16e6.txt.gz"; }

const ClipTokenizer* tokenizer() {
  static const ClipTokenizer* t = fs::exists(vocab_path()) ? new ClipTokenizer(vocab_path()) : nullptr;
  return t;
}

std::u32string u32(std::string_view ascii) { return {ascii.begin(), ascii.end()}; }

}  // namespace

TEST_CASE("ClipTokenizer: every caption of the reference: cleaned text and ids") {
  const ClipTokenizer* tok = tokenizer();
  if (!tok) return m23::testing::skip("no " + vocab_path().string());
  std::ifstream in(fs::path(M23_FIXTURES_DIR) / "text" / "clip_tokens.jsonl");
  REQUIRE(in);
  std::string line;
  int rows = 0, long_rows = 0, wrong = 0;
  while (std::getline(in, line)) {
    const nlohmann::json j = nlohmann::json::parse(line);
    const std::string text = j.at("text");
    const std::vector<int64_t> want = j.at("ids").get<std::vector<int64_t>>();
    INFO("caption ", rows + 1, ": ", nlohmann::json(text).dump());
    if (j.contains("clean")) CHECK(ClipTokenizer::clean(text) == j.at("clean").get<std::string>());
    const std::vector<int64_t> got = tok->encode(text);
    if (got != want) ++wrong;
    CHECK(got == want);
    // clip.tokenize: [start] + ids + [end], zeros after; longer than 77 is an error unless truncated.
    if (want.size() + 2 <= 77) {
      const std::vector<int64_t> ids = tok->tokenize(text);
      REQUIRE(ids.size() == 77);
      CHECK(ids[0] == ClipTokenizer::kStartOfText);
      CHECK(std::equal(want.begin(), want.end(), ids.begin() + 1));
      CHECK(ids[want.size() + 1] == ClipTokenizer::kEndOfText);
      CHECK(std::all_of(ids.begin() + static_cast<std::ptrdiff_t>(want.size()) + 2, ids.end(),
                        [](int64_t v) { return v == 0; }));
    } else {
      ++long_rows;
      CHECK_ERROR(tok->tokenize(text, false, 77, "line 7"), "line 7",
                  std::to_string(want.size() + 2) + " tokens");
      const std::vector<int64_t> ids = tok->tokenize(text, true);
      REQUIRE(ids.size() == 77);
      CHECK(std::equal(want.begin(), want.begin() + 75, ids.begin() + 1));
      CHECK(ids[76] == ClipTokenizer::kEndOfText);
    }
    ++rows;
  }
  CHECK(rows == 3072);
  CHECK(long_rows >= 4);
  CHECK(wrong == 0);
  // Well-known ids: clip.tokenize("a photo of a cat").
  CHECK(tok->encode("a photo of a cat") == std::vector<int64_t>{320, 1125, 539, 320, 2368});
  CHECK(tok->token(320) == "a</w>");
  CHECK(tok->token(49407) == "<|endoftext|>");
}

TEST_CASE("ClipTokenizer: bad vocabularies and text are errors naming them") {
  m23::testing::TempDir dir;
  CHECK_ERROR(ClipTokenizer(dir / "none.txt.gz"), "none.txt.gz", "no such file");
  { std::ofstream(dir / "short.txt") << "#version: 0.2\nt h\nth e</w>\n"; }
  CHECK_ERROR(ClipTokenizer(dir / "short.txt"), "short.txt", "2 merges, fewer than the 48894");
  { std::ofstream(dir / "bad.txt") << "#version: 0.2\nt h\nnot-a-merge\n"; }
  CHECK_ERROR(ClipTokenizer(dir / "bad.txt"), "bad.txt", "line 3", "not a merge");
  CHECK_ERROR(ClipTokenizer::clean("caf\xc3"), "invalid UTF-8 at byte 3");
  if (const ClipTokenizer* tok = tokenizer()) {
    CHECK_ERROR(tok->token(49408), "id 49408 outside");
    CHECK_ERROR(tok->encode("\xff"), "invalid UTF-8");
  }
}

TEST_CASE(
    "ClipTokenizer: Hugging Face's vocab.json + merges.txt give OpenAI's ids; a vocab.json that disagrees is "
    "refused") {
  const ClipTokenizer* tok = tokenizer();
  if (!tok) return m23::testing::skip("no " + vocab_path().string());
  // The pair as Hugging Face's openai/clip-vit-base-patch32 ships it: merges.txt is OpenAI's file's
  // text (its first 48,894 merges are the ones used), vocab.json every symbol with its id.
  m23::testing::TempDir dir;
  const fs::path hf = dir / "hf";
  fs::create_directories(hf);
  std::string merges;
  {
    const std::string cmd =
        "gzip -dc '" + vocab_path().string() + "' > '" + (hf / "merges.txt").string() + "'";
    REQUIRE(std::system(cmd.c_str()) == 0);
  }
  nlohmann::ordered_json vocab;
  for (int64_t id = 0; id < ClipTokenizer::kVocab; ++id) vocab[tok->token(id)] = id;
  { std::ofstream(hf / "vocab.json") << vocab.dump(); }
  for (const fs::path& p : {hf, hf / "vocab.json", hf / "merges.txt"}) {
    INFO(p.string());
    const ClipTokenizer t(p);
    CHECK(t.encode("a photo of a cat") == std::vector<int64_t>{320, 1125, 539, 320, 2368});
    CHECK(t.tokenize("A person walks forward, then turns left.") ==
          tok->tokenize("A person walks forward, then turns left."));
  }
  // One id moved: refused, naming the symbol.
  nlohmann::ordered_json bad = vocab;
  bad["a</w>"] = 321;
  { std::ofstream(hf / "vocab.json") << bad.dump(); }
  CHECK_ERROR(ClipTokenizer(hf), "vocab.json", "'a</w>' -> 321, where the merges give it id 320");
  bad = vocab;
  bad.erase("<|endoftext|>");
  { std::ofstream(hf / "vocab.json") << bad.dump(); }
  CHECK_ERROR(ClipTokenizer(hf), "49407 entries; CLIP's vocabulary has 49408");
  { std::ofstream(hf / "vocab.json") << "[1, 2"; }
  CHECK_ERROR(ClipTokenizer(hf), "vocab.json", "not JSON");
  fs::remove(hf / "merges.txt");
  CHECK_ERROR(ClipTokenizer(hf), "needs vocab.json and merges.txt side by side");
}

TEST_CASE("html_unescape: Python's html.unescape rules") {
  using m23::text::html_unescape;
  CHECK(html_unescape(u32("&amp;&lt;&gt;&quot;&#39;&#x41;&#X42")) == U"&<>\"'AB");
  CHECK(html_unescape(u32("&ampx &lt3 &notit; &notin;")) == U"&x <3 \u00acit; \u2209");
  CHECK(html_unescape(u32("&#0;&#x80;&#x9c;&#xD800;&#x110000;&#99999999999999999999;")) ==
        U"\uFFFD\u20AC\u0153\uFFFD\uFFFD\uFFFD");
  CHECK(html_unescape(u32("a&#1;b&#xfffe;c&#x7f;d")) == U"abcd");  // dropped code points
  CHECK(html_unescape(u32("& &# &#x; &; &unknown; &")) == U"& &# &#x; &; &unknown; &");
  CHECK(html_unescape(u32("&amp;amp;")) == U"&amp;");
  CHECK(html_unescape(u32("&NotNestedGreaterGreater;")) == U"\u2aa2\u0338");  // two code points
}
