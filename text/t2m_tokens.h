#pragma once
// The T2M evaluator's view of a caption (Guo et al. 2022, text-to-motion's WordVectorizer and
// Text2MotionDatasetV2): the caption's HumanML3D token field (`word/UPOS ...`, text::pos_tokens)
// becomes a fixed-length sequence of words and part-of-speech categories
//   [sos] w1 ... wn [eos] [unk]...      n cropped to max_words (20), padded to max_words + 2
// with a length (n + 2) that the text BiGRU reads. Each token's category is one of the 15 of
// POS_enumerator; a word of one of the evaluator's "very important" lists gets its list's category
// instead of its UPOS (e.g. left/Loc_VIP, hand/Body_VIP, walk/Act_VIP, slowly/Desc_VIP), a UPOS
// outside the enumerator is OTHER, and sos/eos/unk are OTHER. The original looks words up in its
// GloVe table and treats a word without a vector as `unk`/OTHER; here the word is kept and the
// caller's word table decides (unknown words map to its unk row, with category OTHER by
// `t2m_category(word, pos, known=false)`).
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace m23::text {

inline constexpr int kT2MPosCategories = 15;
// POS_enumerator's order: the one-hot index of each category.
inline constexpr std::array<std::string_view, kT2MPosCategories> kT2MPosNames = {
    "VERB", "NOUN",    "DET",      "ADP",     "NUM",     "AUX",      "PRON", "ADJ",
    "ADV",  "Loc_VIP", "Body_VIP", "Obj_VIP", "Act_VIP", "Desc_VIP", "OTHER"};
inline constexpr int kT2MOther = 14;
inline constexpr int kT2MMaxWords = 20;  // max_text_len of the evaluation loaders

// The category of `word` tagged `upos`: a VIP list's category if the word is on it, else the
// UPOS's index, else OTHER. known = false (the word has no vector): OTHER, as the original.
int t2m_category(std::string_view word, std::string_view upos, bool known = true);

struct T2MTokens {
  std::vector<std::string> words;  // max_words + 2 entries: "sos", words, "eos", "unk" padding
  std::vector<int> pos;            // category of each entry
  int64_t length = 0;              // n + 2 (sos and eos included)
};

// `tokens`: a HumanML3D token field ("a/DET man/NOUN walk/VERB"); an empty field gives sos eos.
// A token without '/' is an m23::Error naming it.
T2MTokens t2m_tokens(std::string_view tokens, int max_words = kT2MMaxWords);

}  // namespace m23::text
