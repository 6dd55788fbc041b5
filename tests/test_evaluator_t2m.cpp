// The published T2M evaluator's files (Evaluator::load_t2m, pipeline/evaluator.h) in their formats
// (tests/fixtures/t2m/published/gen_published_t2m.py: finest.tar in torch's legacy format, the GloVe
// pickles, mean/std), at small sizes: text and motion embeddings against PyTorch's, and errors.
#include <doctest/doctest.h>

#include <fstream>

#include "pipeline/evaluator.h"
#include "tests/fixture.h"
#include "tests/test_util.h"

namespace {

namespace fs = std::filesystem;
const fs::path kDir = fs::path(M23_FIXTURES_DIR) / "t2m" / "published";

std::vector<std::string> token_fields() {
  std::ifstream in(kDir / "tokens.txt");
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

void copy_dir(const fs::path& to) { fs::copy(kDir, to, fs::copy_options::recursive); }

}  // namespace

TEST_CASE("Evaluator::load_t2m: the published files' formats give PyTorch's embeddings") {
  const auto ev = m23::pipeline::Evaluator::open("t2m:" + kDir.string());
  CHECK(ev->config().size == "tiny");
  const m23::testing::Fixture fx("t2m/published", "expected");
  const std::vector<std::string> fields = token_fields();
  REQUIRE(fields.size() == 4);
  CHECK(m23::testing::max_abs_diff(ev->embed_texts(fields), fx("text")) < 1e-5);
  const m23::Tensor feats = fx("features");
  const std::vector<int64_t> lens = fx.ints("lengths");
  std::vector<m23::Tensor> motions;
  for (int64_t i = 0; i < 3; ++i)
    motions.push_back(feats.select(0, i).slice(0, 0, lens[static_cast<size_t>(i)]));
  CHECK(m23::testing::max_abs_diff(ev->embed_features(motions), fx("motion")) < 1e-5);
  // Each alone, as the batch (no item sees another's padding).
  CHECK(m23::testing::max_abs_diff(ev->embed_features({motions[1]}), fx("motion").slice(0, 1, 2)) < 1e-5);
  // "cartwheel" has no vector: unk, OTHER; the known words keep theirs.
  CHECK(ev->vocabulary().id("cartwheel") == m23::text::Vocabulary::kUnk);
  CHECK(ev->vocabulary().id("chair") != m23::text::Vocabulary::kUnk);
}

TEST_CASE("Evaluator::load_t2m: missing and malformed files are named") {
  m23::testing::TempDir tmp;
  CHECK_ERROR(m23::pipeline::Evaluator::open("t2m:" + (tmp / "none").string()), "not a directory");
  {
    copy_dir(tmp / "a");
    fs::remove(tmp / "a" / "finest.tar");
    CHECK_ERROR(m23::pipeline::Evaluator::load_t2m(tmp / "a"), "no finest.tar",
                "text_mot_match/model/finest.tar");
  }
  {
    copy_dir(tmp / "b");
    fs::remove(tmp / "b" / "glove" / "our_vab_idx.pkl");
    CHECK_ERROR(m23::pipeline::Evaluator::load_t2m(tmp / "b"), "glove/our_vab_idx.pkl");
  }
  {
    copy_dir(tmp / "c");
    std::ofstream(tmp / "c" / "glove" / "our_vab_words.pkl", std::ios::trunc) << "not a pickle";
    CHECK_ERROR(m23::pipeline::Evaluator::load_t2m(tmp / "c"), "our_vab_words.pkl", "byte 0");
  }
  {
    copy_dir(tmp / "d");
    fs::remove(tmp / "d" / "meta" / "std.npy");
    CHECK_ERROR(m23::pipeline::Evaluator::load_t2m(tmp / "d"), "no std.npy");
  }
  {  // moved into the published tree's place: found there
    fs::create_directories(tmp / "e" / "text_mot_match" / "model");
    copy_dir(tmp / "e2");
    fs::rename(tmp / "e2" / "finest.tar", tmp / "e2" / "text_mot_match_finest.tar");
    fs::create_directories(tmp / "e2" / "text_mot_match" / "model");
    fs::rename(tmp / "e2" / "text_mot_match_finest.tar",
               tmp / "e2" / "text_mot_match" / "model" / "finest.tar");
    CHECK(m23::pipeline::Evaluator::load_t2m(tmp / "e2")->config().size == "tiny");
  }
}
