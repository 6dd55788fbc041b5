#include "text/t2m_tokens.h"

#include <algorithm>

#include "tensor/error.h"

namespace m23::text {
namespace {

// The word lists of text-to-motion's word_vectorizer.py (facts of the evaluator's input encoding).
constexpr std::string_view kLoc[] = {
    "left",     "right", "clockwise", "counterclockwise", "anticlockwise", "forward", "back",
    "backward", "up",    "down",      "straight",         "curve"};
constexpr std::string_view kBody[] = {"arm", "chin",  "foot", "feet", "face",     "hand", "mouth",
                                      "leg", "waist", "eye",  "knee", "shoulder", "thigh"};
constexpr std::string_view kObj[] = {"stair", "dumbbell", "chair",    "window",   "floor",
                                     "car",   "ball",     "handrail", "baseball", "basketball"};
constexpr std::string_view kAct[] = {"walk",    "run",    "swing",  "pick",  "bring",   "kick", "put",
                                     "squat",   "throw",  "hop",    "dance", "jump",    "turn", "stumble",
                                     "stop",    "sit",    "lift",   "lower", "raise",   "wash", "stand",
                                     "kneel",   "stroll", "rub",    "bend",  "balance", "flap", "jog",
                                     "shuffle", "lean",   "rotate", "spin",  "spread",  "climb"};
constexpr std::string_view kDesc[] = {"slowly", "carefully", "fast", "careful", "slow",    "quickly",
                                      "happy",  "angry",     "sad",  "happily", "angrily", "sadly"};

template <size_t N>
bool in(const std::string_view (&list)[N], std::string_view w) {
  return std::find(std::begin(list), std::end(list), w) != std::end(list);
}

int index_of(std::string_view name) {
  for (int i = 0; i < kT2MPosCategories; ++i)
    if (kT2MPosNames[static_cast<size_t>(i)] == name) return i;
  return kT2MOther;
}

}  // namespace

int t2m_category(std::string_view word, std::string_view upos, bool known) {
  if (!known) return kT2MOther;
  // The original checks the lists in VIP_dict's order and keeps the last match; the lists are
  // disjoint, so the order does not matter.
  if (in(kLoc, word)) return index_of("Loc_VIP");
  if (in(kBody, word)) return index_of("Body_VIP");
  if (in(kObj, word)) return index_of("Obj_VIP");
  if (in(kAct, word)) return index_of("Act_VIP");
  if (in(kDesc, word)) return index_of("Desc_VIP");
  if (upos.find("VIP") != std::string_view::npos) return kT2MOther;  // not a UPOS
  return index_of(upos);
}

T2MTokens t2m_tokens(std::string_view tokens, int max_words) {
  M23_CHECK(max_words >= 1, "t2m_tokens: max_words {} must be >= 1", max_words);
  T2MTokens out;
  out.words.emplace_back("sos");
  out.pos.push_back(kT2MOther);
  size_t i = 0;
  int n = 0;
  while (i < tokens.size()) {
    while (i < tokens.size() && tokens[i] == ' ') ++i;
    if (i >= tokens.size()) break;
    size_t j = tokens.find(' ', i);
    if (j == std::string_view::npos) j = tokens.size();
    std::string_view tok = tokens.substr(i, j - i);
    i = j;
    size_t slash = tok.rfind('/');
    M23_CHECK(slash != std::string_view::npos && slash > 0 && slash + 1 < tok.size(),
              "t2m_tokens: token '{}' is not word/POS (in \"{}\")", tok, tokens);
    if (n >= max_words) continue;  // cropped, as the loaders crop to max_text_len
    std::string_view word = tok.substr(0, slash), upos = tok.substr(slash + 1);
    out.words.emplace_back(word);
    out.pos.push_back(t2m_category(word, upos));
    ++n;
  }
  out.words.emplace_back("eos");
  out.pos.push_back(kT2MOther);
  out.length = static_cast<int64_t>(out.words.size());
  while (out.words.size() < static_cast<size_t>(max_words + 2)) {
    out.words.emplace_back("unk");
    out.pos.push_back(kT2MOther);
  }
  return out;
}

}  // namespace m23::text
