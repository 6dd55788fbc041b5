// text/: tokenizer, left/right mirroring, the lexicon POS tagger, the vocabulary.
#include <doctest/doctest.h>

#include <algorithm>

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "tensor/error.h"
#include "tests/test_util.h"
#include "text/t2m_tokens.h"
#include "text/tokenize.h"
#include "text/utf8.h"
#include "text/vocabulary.h"

using m23::testing::error_of;
using m23::text::mirror_left_right;
using m23::text::pos_tokens;
using m23::text::tokenize;
using m23::text::Vocabulary;
using Words = std::vector<std::string>;

namespace {

std::filesystem::path temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("m23_test_text_" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

void write_text(const std::filesystem::path& p, const std::string& content) {
  std::ofstream(p, std::ios::binary) << content;
}

}  // namespace

TEST_CASE("tokenize: words lower-cased, punctuation split") {
  CHECK(tokenize("a man walks, then runs.") == Words{"a", "man", "walks", ",", "then", "runs", "."});
  CHECK(tokenize("A Person JUMPS!") == Words{"a", "person", "jumps", "!"});
  CHECK(tokenize("") == Words{});
  CHECK(tokenize("  \t\n ") == Words{});
  CHECK(tokenize("(slowly)...") == Words{"(", "slowly", ")", ".", ".", "."});
  CHECK(tokenize("walks  forward;turns") == Words{"walks", "forward", ";", "turns"});
}

TEST_CASE("tokenize: hyphens, numbers, apostrophes") {
  CHECK(tokenize("a t-pose, counter-clockwise") == Words{"a", "t-pose", ",", "counter-clockwise"});
  CHECK(tokenize("- stands -") == Words{"-", "stands", "-"});
  CHECK(tokenize("walks--runs") == Words{"walks", "-", "-", "runs"});
  CHECK(tokenize("turns 1.5 times, 2 steps.") == Words{"turns", "1.5", "times", ",", "2", "steps", "."});
  CHECK(tokenize("the man's arm") == Words{"the", "man", "'s", "arm"});
  CHECK(tokenize("Don't stop") == Words{"do", "n't", "stop"});
  CHECK(tokenize("they're 'fast'") == Words{"they", "'re", "'", "fast", "'"});
  CHECK(tokenize("rock'n'roll") == Words{"rock", "'", "n", "'", "roll"});
}

TEST_CASE("mirror_left_right: swaps whole words, keeps case and punctuation") {
  CHECK(mirror_left_right("a man kicks with his left leg.") == "a man kicks with his right leg.");
  CHECK(mirror_left_right("Left hand up, RIGHT foot forward") == "Right hand up, LEFT foot forward");
  CHECK(mirror_left_right("turns right then left") == "turns left then right");
  CHECK(mirror_left_right("moves leftward, then Rightwards!") == "moves rightward, then Leftwards!");
  CHECK(mirror_left_right("spins clockwise") == "spins counterclockwise");
  CHECK(mirror_left_right("spins counterclockwise") == "spins clockwise");
  CHECK(mirror_left_right("spins Counter-Clockwise twice") == "spins Clockwise twice");
  CHECK(mirror_left_right("spins anti-clockwise") == "spins clockwise");
  CHECK(mirror_left_right("a left-handed throw") == "a right-handed throw");
  // Words that merely contain left/right are untouched.
  const std::string keep = "eats leftovers, stands upright in bright light; counter-attack";
  CHECK(mirror_left_right(keep) == keep);
  CHECK(mirror_left_right("leftover rightly lefty") == "leftover rightly lefty");
  CHECK(mirror_left_right("") == "");
  CHECK(mirror_left_right("  left\t") == "  right\t");
  CHECK(mirror_left_right("(left)") == "(right)");
  // Mirroring twice is the identity for the symmetric pairs.
  const std::string s = "Steps LEFT, leftward, then right.";
  CHECK(mirror_left_right(mirror_left_right(s)) == s);
}

TEST_CASE("pos_tokens: HumanML3D-like captions") {
  // The example of HumanML3D's texts/ files.
  CHECK(pos_tokens("a man kicks something or someone with his left leg.") ==
        "a/DET man/NOUN kick/VERB something/PRON or/CCONJ someone/PRON with/ADP his/DET left/ADJ leg/NOUN");
  CHECK(pos_tokens("A person walks forward, turns around and walks back.") ==
        "a/DET person/NOUN walk/VERB forward/ADV turn/VERB around/ADV and/CCONJ walk/VERB back/ADV");
  CHECK(pos_tokens("the person is running in a circle") ==
        "the/DET person/NOUN is/AUX run/VERB in/ADP a/DET circle/NOUN");
  CHECK(pos_tokens("someone takes two steps to the left") ==
        "someone/PRON take/VERB two/NUM step/NOUN to/ADP the/DET left/NOUN");
  CHECK(pos_tokens("a person jumps up and down") == "a/DET person/NOUN jump/VERB up/ADV and/CCONJ down/ADV");
  CHECK(pos_tokens("he raises his right arm to wave") ==
        "he/PRON raise/VERB his/DET right/ADJ arm/NOUN to/PART wave/VERB");
  CHECK(pos_tokens("the man slowly bends his knees") ==
        "the/DET man/NOUN slowly/ADV bend/VERB his/DET knee/NOUN");
  CHECK(pos_tokens("a person does a kick") == "a/DET person/NOUN do/VERB a/DET kick/NOUN");
  CHECK(pos_tokens("a woman dancing happily") == "a/DET woman/NOUN dance/VERB happily/ADV");
  // Coordination keeps the tag of the first conjunct; a comma ends the context.
  CHECK(pos_tokens("crawls on hands and knees") == "crawl/VERB on/ADP hand/NOUN and/CCONJ knee/NOUN");
  CHECK(pos_tokens("he kicks and punches") == "he/PRON kick/VERB and/CCONJ punch/VERB");
  CHECK(pos_tokens("walks forward, turns") == "walk/VERB forward/ADV turn/VERB");
  CHECK(pos_tokens("walks up the stairs") == "walk/VERB up/ADP the/DET stair/NOUN");
  CHECK(pos_tokens("he is injured and limping") == "he/PRON is/AUX injured/ADJ and/CCONJ limp/VERB");
  CHECK(pos_tokens("throws a ball overhand") == "throw/VERB a/DET ball/NOUN overhand/ADV");
  CHECK(pos_tokens("looks around as if confused") == "look/VERB around/ADV as/SCONJ if/SCONJ confused/ADJ");
  CHECK(pos_tokens("the man is boxing, throwing punches with both fists") ==
        "the/DET man/NOUN is/AUX box/VERB throw/VERB punch/NOUN with/ADP both/DET fist/NOUN");
  // Hyphens removed first, digits and punctuation dropped, unknown words are nouns.
  CHECK(pos_tokens("stands in a t-pose for 3 seconds.") ==
        "stand/VERB in/ADP a/DET tpose/NOUN for/ADP second/NOUN");
  CHECK(pos_tokens("a man's feet") == "a/DET man/NOUN foot/NOUN");
  CHECK(pos_tokens("the zorblax") == "the/DET zorblax/NOUN");
  CHECK(pos_tokens("") == "");
  CHECK(pos_tokens("...!") == "");
}

TEST_CASE("Vocabulary: build orders by count then word, specials first") {
  const Vocabulary v = Vocabulary::build({"a man walks.", "A man runs", "walks"}, 1);
  // counts: a 2, man 2, walks 2, . 1, runs 1
  CHECK(v.tokens() == Words{"<pad>", "<unk>", "<sos>", "<eos>", "a", "man", "walks", ".", "runs"});
  CHECK(v.id("man") == 5);
  CHECK(v.id("zebra") == Vocabulary::kUnk);
  CHECK(v.token(8) == "runs");
  CHECK_THROWS_AS(v.token(9), m23::Error);
  CHECK_THROWS_AS(v.token(-1), m23::Error);
  // The same captions in another order give the same vocabulary.
  CHECK(Vocabulary::build({"walks", "A man runs", "a man walks."}) == v);
  const Vocabulary v2 = Vocabulary::build({"a man walks.", "A man runs", "walks"}, 2);
  CHECK(v2.tokens() == Words{"<pad>", "<unk>", "<sos>", "<eos>", "a", "man", "walks"});
  CHECK_THROWS_AS(Vocabulary::build({"a"}, 0), m23::Error);
}

TEST_CASE("Vocabulary: encode, the null caption, truncation") {
  const Vocabulary v = Vocabulary::build({"a man walks.", "A man runs", "walks"});
  const auto e = v.encode("A man jumps.");
  CHECK(e.ids == std::vector<int64_t>{2, 4, 5, 1, 7, 3});
  CHECK(e.length == 6);
  const auto null = v.encode("");
  CHECK(null.ids == std::vector<int64_t>{Vocabulary::kSos, Vocabulary::kEos});
  CHECK(null.length == 2);
  const auto t = v.encode("a man walks . runs", 4);
  CHECK(t.ids == std::vector<int64_t>{2, 4, 5, 3});
  CHECK(v.encode("a man walks", 2).ids == std::vector<int64_t>{2, 3});
  CHECK_THROWS_AS(v.encode("a", 1), m23::Error);
  // 100 words -> 77 tokens with <eos> last.
  std::string long_caption;
  for (int i = 0; i < 100; ++i) long_caption += "man ";
  const auto l = v.encode(long_caption);
  CHECK(l.length == 77);
  CHECK(l.ids.size() == 77);
  CHECK(l.ids.front() == Vocabulary::kSos);
  CHECK(l.ids.back() == Vocabulary::kEos);
  CHECK(l.ids[75] == 5);
}

TEST_CASE("Vocabulary: coverage says which words encode() reads as <unk> and how many it drops") {
  const Vocabulary v = Vocabulary::build({"a man walks.", "A man runs", "walks"});
  const auto c = v.coverage("A man jumps and sits, then jumps.");
  // Each once, in order; punctuation is a token too ("." is in the vocabulary, "," is not).
  CHECK(c.unknown == std::vector<std::string>{"jumps", "and", "sits", ",", "then"});
  CHECK(c.words == static_cast<int64_t>(tokenize("A man jumps and sits, then jumps.").size()));
  CHECK(c.dropped == 0);
  // The words it reads as <unk> are exactly encode()'s <unk> ids.
  const auto e = v.encode("A man jumps and sits, then jumps.");
  const auto words = tokenize("A man jumps and sits, then jumps.");
  for (size_t i = 0; i < words.size(); ++i)
    CHECK((e.ids[i + 1] == Vocabulary::kUnk) ==
          (std::find(c.unknown.begin(), c.unknown.end(), words[i]) != c.unknown.end()));
  CHECK(v.coverage("a man walks").unknown.empty());
  std::string long_caption;
  for (int i = 0; i < 100; ++i) long_caption += "man ";
  const auto l = v.coverage(long_caption);
  CHECK(l.words == 100);
  CHECK(l.dropped == 25);  // 75 words fit between <sos> and <eos>
  CHECK(v.coverage("a man walks", 3).dropped == 2);
  CHECK_THROWS_AS(v.coverage("a", 1), m23::Error);
}

TEST_CASE("Vocabulary: save and load round trip, errors name file:line") {
  const auto dir = temp_dir("vocab");
  const Vocabulary v = Vocabulary::build({"a man walks.", "A man runs", "walks"});
  v.save(dir / "vocab.txt");
  CHECK(Vocabulary::load(dir / "vocab.txt") == v);
  CHECK(Vocabulary::load(dir / "vocab.txt").encode("a man runs").ids == v.encode("a man runs").ids);
  // The file is the header then one token per line.
  std::ifstream in(dir / "vocab.txt");
  std::string first, second;
  std::getline(in, first);
  std::getline(in, second);
  CHECK(first == "m23-vocabulary 1");
  CHECK(second == "<pad>");
  // The same format in memory (a checkpoint's metadata), with errors naming the source.
  CHECK(Vocabulary::from_text(v.to_text(), "meta") == v);
  std::string broken = v.to_text();
  broken.replace(broken.find("<unk>"), 5, "<unk> x");
  try {
    (void)Vocabulary::from_text(broken, "meta");
    FAIL("no error");
  } catch (const m23::Error& e) {
    CHECK(std::string(e.what()).find("meta:3") != std::string::npos);
  }
  // Only the specials survive a round trip too.
  Vocabulary().save(dir / "empty.txt");
  CHECK(Vocabulary::load(dir / "empty.txt").size() == 4);

  const auto bad = [&](const std::string& content) {
    write_text(dir / "bad.txt", content);
    return error_of([&] { Vocabulary::load(dir / "bad.txt"); });
  };
  const std::string ok = "m23-vocabulary 1\n<pad>\n<unk>\n<sos>\n<eos>\n";
  CHECK(bad("").find("bad.txt:1: empty file") != std::string::npos);
  CHECK(bad("m23-vocabulary 2\n<pad>\n").find("bad.txt:1: header") != std::string::npos);
  CHECK(bad(ok + "man\n\nwalks\n").find("bad.txt:7: empty line") != std::string::npos);
  CHECK(bad(ok + "man\nwalks\nman\n").find("bad.txt:8: duplicate token \"man\" (first at line 6)") !=
        std::string::npos);
  CHECK(bad(ok + "two words\n").find("bad.txt:6: token \"two words\" contains whitespace") !=
        std::string::npos);
  CHECK(bad("m23-vocabulary 1\n<pad>\n<sos>\n").find("bad.txt:3: expected special token <unk>") !=
        std::string::npos);
  CHECK(bad("m23-vocabulary 1\n<pad>\n<unk>\n").find("bad.txt:3: file ends before") != std::string::npos);
  CHECK(bad(ok + "man\n<unk>\n").find("bad.txt:7: duplicate token \"<unk>\"") != std::string::npos);
  CHECK(error_of([&] { Vocabulary::load(dir / "missing.txt"); }).find("missing.txt: cannot open") !=
        std::string::npos);
  // A failed save leaves nothing (a directory in the way of the file).
  std::filesystem::create_directories(dir / "isdir");
  CHECK_THROWS_AS(v.save(dir / "isdir"), m23::Error);
  std::filesystem::remove_all(dir);
}

TEST_CASE("t2m_tokens: sos/eos, VIP categories, padding and cropping as the evaluator loaders") {
  using m23::text::kT2MOther;
  namespace text = m23::text;
  auto t = text::t2m_tokens("a/DET man/NOUN walk/VERB forward/ADV slowly/ADV with/ADP his/DET hand/NOUN");
  CHECK(t.length == 10);
  REQUIRE(t.words.size() == 22);
  CHECK(t.words[0] == "sos");
  CHECK(t.words[9] == "eos");
  CHECK(t.words[10] == "unk");
  CHECK(t.words[21] == "unk");
  // a DET, man NOUN, walk Act_VIP, forward Loc_VIP, slowly Desc_VIP, with ADP, his DET, hand Body_VIP
  const std::vector<int> want = {kT2MOther, 2, 1, 12, 9, 13, 3, 2, 10, kT2MOther};
  for (size_t i = 0; i < want.size(); ++i) CHECK(t.pos[i] == want[i]);
  for (size_t i = 10; i < 22; ++i) CHECK(t.pos[i] == kT2MOther);
  CHECK(text::t2m_category("ball", "NOUN") == 11);  // Obj_VIP
  CHECK(text::t2m_category("quickly", "ADV") == 13);
  CHECK(text::t2m_category("then", "CCONJ") == kT2MOther);  // not in POS_enumerator
  CHECK(text::t2m_category("man", "NOUN", /*known=*/false) == kT2MOther);
  CHECK(text::t2m_category("x", "Loc_VIP") == kT2MOther);

  // 25 words: cropped to 20 between sos and eos, no padding.
  std::string many;
  for (int i = 0; i < 25; ++i) {
    if (i) many += ' ';
    many += "step/VERB";
  }
  auto c = text::t2m_tokens(many);
  CHECK(c.length == 22);
  CHECK(c.words.size() == 22);
  CHECK(c.words[21] == "eos");
  auto e = text::t2m_tokens("");
  CHECK(e.length == 2);
  CHECK(e.words[1] == "eos");
  CHECK_THROWS_WITH_AS(text::t2m_tokens("a/DET man"), doctest::Contains("'man' is not word/POS"), m23::Error);
}

TEST_CASE("UTF-8: well-formed text passes, every kind of ill-formed sequence is found at its byte") {
  using m23::text::check_utf8;
  using m23::text::invalid_utf8_at;
  for (const std::string ok : {"", "a person walks", "caf\xc3\xa9", "\xe2\x80\x94 dash",
                               "\xf0\x9f\x9a\xb6 emoji", "\xed\x9f\xbf", "\xf4\x8f\xbf\xbf", "\xef\xbf\xbd"})
    CHECK_MESSAGE(!invalid_utf8_at(ok), ok);
  struct Bad {
    std::string s;
    size_t at;
  };
  const std::vector<Bad> bad = {
      {"ab\xff", 2},            // never in UTF-8
      {"a\x80", 1},             // a stray continuation byte
      {"\xc3(", 0},             // the second byte is not a continuation
      {"x\xc3", 1},             // truncated at the end
      {"\xc0\xaf", 0},          // overlong '/'
      {"\xe0\x80\xaf", 0},      // overlong, three bytes
      {"\xf0\x80\x80\xaf", 0},  // overlong, four bytes
      {"ok \xed\xa0\x80", 3},   // a surrogate (U+D800)
      {"\xf4\x90\x80\x80", 0},  // past U+10FFFF
      {"\xf5\x80\x80\x80", 0},  // a lead byte past 0xF4
      {"\xe2\x82", 0},          // truncated three-byte sequence
      {"\xe2\x28\xa1", 0},      // a bad second byte
      {"\xe2\x82\x28", 0},      // a bad third byte
      {"\xf0\x9f\x9a\x28", 0},  // a bad fourth byte
  };
  for (const Bad& b : bad) {
    CAPTURE(b.s);
    CHECK(invalid_utf8_at(b.s) == b.at);
  }
  CHECK_THROWS_WITH_AS(check_utf8("a person \xff walks", "prompt 2"),
                       "prompt 2: invalid UTF-8 at byte 9 (ff 20 77 61)", m23::Error);
  CHECK_NOTHROW(check_utf8("caf\xc3\xa9", "prompt"));
}
