// text::pos_tokens: a lexicon tagger for HumanML3D's `lemma/UPOS` token field (text/tokenize.h
// documents the rules; text/pos_lexicon.cpp holds the words).
#include <optional>
#include <string>
#include <vector>

#include "text/pos_lexicon.h"
#include "text/tokenize.h"

namespace m23::text {
namespace {

using detail::PosLexicon;

bool ends_with(const std::string& w, std::string_view suffix) {
  return w.size() > suffix.size() && w.compare(w.size() - suffix.size(), suffix.size(), suffix) == 0;
}
std::string drop(const std::string& w, size_t n) { return w.substr(0, w.size() - n); }
bool is_vowel(char c) { return c == 'a' || c == 'e' || c == 'i' || c == 'o' || c == 'u'; }

// The base form of a verb form of `w` whose base is in the lexicon, or nullopt.
std::optional<std::string> verb_lemma(const PosLexicon& lx, const std::string& w) {
  if (lx.verbs.count(w)) return w;
  if (auto it = lx.verb_forms.find(w); it != lx.verb_forms.end()) return it->second;
  std::vector<std::string> cands;
  for (std::string_view suffix : {"ing", "ed"}) {
    if (!ends_with(w, suffix)) continue;
    const std::string stem = drop(w, suffix.size());
    cands.push_back(stem);
    cands.push_back(stem + "e");  // dancing -> dance, waved -> wave
    if (stem.size() >= 2 && stem.back() == stem[stem.size() - 2] && !is_vowel(stem.back()))
      cands.push_back(drop(stem, 1));  // stepping -> step
    if (suffix == "ed" && stem.size() >= 2 && stem.back() == 'i')
      cands.push_back(drop(stem, 1) + "y");  // carried -> carry
  }
  if (ends_with(w, "ies")) cands.push_back(drop(w, 3) + "y");  // carries -> carry
  if (ends_with(w, "es")) cands.push_back(drop(w, 2));         // punches -> punch
  if (ends_with(w, "s") && !ends_with(w, "ss")) cands.push_back(drop(w, 1));
  for (const std::string& c : cands)
    if (lx.verbs.count(c)) return c;
  return std::nullopt;
}

// The singular of a noun form of `w` whose singular is in the lexicon, or nullopt.
std::optional<std::string> noun_lemma(const PosLexicon& lx, const std::string& w) {
  if (lx.nouns.count(w)) return w;
  if (auto it = lx.noun_forms.find(w); it != lx.noun_forms.end()) return it->second;
  std::vector<std::string> cands;
  if (ends_with(w, "ies")) cands.push_back(drop(w, 3) + "y");
  if (ends_with(w, "es")) cands.push_back(drop(w, 2));
  if (ends_with(w, "s") && !ends_with(w, "ss")) cands.push_back(drop(w, 1));
  for (const std::string& c : cands)
    if (lx.nouns.count(c)) return c;
  return std::nullopt;
}

// What the lexicon allows for one word, before context.
struct Candidates {
  std::string fixed;                      // a closed-class tag, or ""
  std::optional<std::string> noun, verb;  // lemmas
  bool adj = false, adv = false;

  // The tag to assume for a neighbour (an ambiguous noun/verb counts as NOUN).
  std::string base() const {
    if (!fixed.empty()) return fixed;
    if (noun) return "NOUN";
    if (verb) return "VERB";
    if (adj) return "ADJ";
    if (adv) return "ADV";
    return "NOUN";
  }
};

bool has_suffix_of(const std::string& w, std::initializer_list<std::string_view> suffixes) {
  for (std::string_view s : suffixes)
    if (ends_with(w, s) && w.size() >= s.size() + 3) return true;
  return false;
}

Candidates lookup(const PosLexicon& lx, const std::string& w) {
  Candidates c;
  if (auto it = lx.fixed.find(w); it != lx.fixed.end()) c.fixed = it->second;
  c.noun = noun_lemma(lx, w);
  c.verb = verb_lemma(lx, w);
  c.adj = lx.adjectives.count(w) > 0;
  c.adv = lx.adverbs.count(w) > 0 || (ends_with(w, "ly") && w.size() > 4 && !c.adj && !c.noun);
  if (c.fixed.empty() && !c.noun && !c.verb && !c.adj && !c.adv &&
      has_suffix_of(w, {"ful", "ous", "ive", "al", "ic", "less", "able", "ish"}))
    c.adj = true;
  return c;
}

bool is_nominal(const std::string& tag) {
  return tag == "NOUN" || tag == "PRON" || tag == "DET" || tag == "NUM" || tag == "PROPN" || tag == "ADJ";
}

}  // namespace

std::string pos_tokens(std::string_view caption) {
  const PosLexicon& lx = detail::pos_lexicon();
  // HumanML3D's process_text: hyphens removed, then only purely alphabetic tokens kept.
  std::string dehyphenated;
  dehyphenated.reserve(caption.size());
  for (char ch : caption)
    if (ch != '-') dehyphenated.push_back(ch);
  // Tokens that are not purely alphabetic are not written, but punctuation still ends the context
  // of its neighbours ("walks forward, turns": "turns" follows a clause boundary, not "forward").
  std::vector<std::string> words;
  std::vector<Candidates> cands;
  for (std::string& t : tokenize(dehyphenated)) {
    bool alpha = !t.empty();
    for (char ch : t) alpha &= ((ch >= 'a' && ch <= 'z') || static_cast<unsigned char>(ch) >= 0x80);
    const bool word_like = (t[0] >= 'a' && t[0] <= 'z') || (t[0] >= '0' && t[0] <= '9') || t[0] == '\'' ||
                           static_cast<unsigned char>(t[0]) >= 0x80;
    if (alpha) {
      cands.push_back(lookup(lx, t));
      words.push_back(std::move(t));
    } else if (!word_like && !words.empty() && !words.back().empty()) {
      words.emplace_back();  // a boundary marker: "" with the tag PUNCT
      cands.push_back(Candidates{"PUNCT", std::nullopt, std::nullopt, false, false});
    }
  }

  std::string out;
  std::string prev_tag, prev_word, before_conj_tag;
  for (size_t i = 0; i < words.size(); ++i) {
    const std::string& w = words[i];
    const Candidates& c = cands[i];
    if (w.empty()) {
      prev_tag = "PUNCT";
      prev_word.clear();
      continue;
    }
    const std::string next = i + 1 < words.size() ? cands[i + 1].base() : "";
    const bool next_verb_base = i + 1 < words.size() && lx.verbs.count(words[i + 1]) > 0;
    // A noun position: after a determiner, adjective, number, a verb (its object) or a
    // preposition other than the infinitive "to".
    // ("hands and knees": a coordinated noun/verb word takes the tag before the conjunction).
    const bool noun_slot = (prev_tag == "CCONJ" && before_conj_tag == "NOUN") || prev_tag == "DET" ||
                           prev_tag == "ADJ" || prev_tag == "NUM" || prev_tag == "VERB" ||
                           (prev_tag == "ADP" && prev_word != "to");
    std::string tag, lemma = w;
    if (w == "left" || w == "right") {
      tag = (next == "NOUN" || next == "ADJ") ? "ADJ" : prev_tag == "DET" ? "NOUN" : "ADV";
    } else if (w == "to") {
      tag = next_verb_base ? "PART" : "ADP";
    } else if (!c.fixed.empty()) {
      tag = c.fixed;
      if (tag == "ADP" && c.adv && !is_nominal(next)) tag = "ADV";  // "stands up", "turns around."
      if (tag == "AUX" && (w == "has" || w == "have" || w == "had" || w == "having") && next != "VERB" &&
          next != "ADV" && next != "AUX" && next != "PART") {
        tag = "VERB";  // "has his hands up": the main verb
        lemma = "have";
      }
    } else if (c.adj && next == "NOUN") {
      tag = "ADJ";
    } else if (c.noun && c.adv) {
      // "his back" vs "walks back", "a circle" vs "turns clockwise"
      const bool after_modifier = prev_tag == "DET" || prev_tag == "ADJ" || prev_tag == "NUM" ||
                                  (prev_tag == "ADP" && prev_word != "to");
      tag = after_modifier ? "NOUN" : "ADV";
      if (after_modifier) lemma = *c.noun;
    } else if (c.noun && (noun_slot || !c.verb)) {
      tag = "NOUN";
      lemma = *c.noun;
    } else if (c.verb && c.adj && !ends_with(w, "ing") && (prev_tag == "AUX" || prev_tag == "DET")) {
      tag = "ADJ";  // "is injured", "a bent knee" (before a noun handled above)
    } else if (c.verb) {
      tag = "VERB";
      lemma = *c.verb;
    } else if (c.adv) {
      tag = "ADV";
    } else if (c.adj) {
      tag = "ADJ";
    } else {
      tag = "NOUN";
    }
    if (!out.empty()) out.push_back(' ');
    out += lemma;
    out.push_back('/');
    out += tag;
    if (tag == "CCONJ") before_conj_tag = prev_tag;
    prev_tag = tag;
    prev_word = w;
  }
  return out;
}

}  // namespace m23::text
