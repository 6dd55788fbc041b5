#pragma once
// The word lists behind text::pos_tokens (text/pos_lexicon.cpp): an internal header of m23_text.
#include <string>
#include <string_view>
#include <unordered_map>
#include <unordered_set>

namespace m23::text::detail {

struct PosLexicon {
  // Closed-class and fixed words -> UPOS (DET, PRON, ADP, CCONJ, SCONJ, AUX, PART, NUM, INTJ, ...).
  std::unordered_map<std::string, std::string> fixed;
  std::unordered_set<std::string> verbs;                    // base forms
  std::unordered_map<std::string, std::string> verb_forms;  // irregular inflection -> base
  std::unordered_set<std::string> nouns;                    // singular forms
  std::unordered_map<std::string, std::string> noun_forms;  // irregular plural -> singular
  std::unordered_set<std::string> adjectives;
  std::unordered_set<std::string> adverbs;  // words also in `adjectives` are ADJ before a noun
};

// Built once on first use (thread-safe static).
const PosLexicon& pos_lexicon();

}  // namespace m23::text::detail
