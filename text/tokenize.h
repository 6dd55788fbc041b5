#pragma once
// Caption text processing shared by the datasets (data/) and the text encoders (nn/):
// a word tokenizer, left/right mirroring of captions (for mirrored motion clips) and a lexicon
// part-of-speech tagger producing HumanML3D's `lemma/UPOS` token field.
//
// Everything here is byte-oriented ASCII: letters are lower-cased with ASCII rules only; bytes
// >= 0x80 (UTF-8 of accented letters) count as letters and are kept unchanged, so no input is
// rejected and nothing throws.
#include <string>
#include <string_view>
#include <vector>

namespace m23::text {

// Lower-case word tokens with punctuation split off as its own tokens:
//   "A man walks, then runs." -> a man walks , then runs .
// Rules (in this order, applied to runs between whitespace):
//   - a word is a maximal run of letters/digits; an inner hyphen between two letters/digits stays
//     in the word ("t-pose", "counter-clockwise", "zig-zag"), as does a decimal point between
//     digits ("1.5");
//   - an apostrophe clitic is split off spaCy-style: "man's" -> man 's, "don't" -> do n't,
//     "they're" -> they 're; a lone apostrophe or quote is punctuation;
//   - every other character (. , ; : ! ? ( ) " / etc.) is a token of its own.
// The empty or all-whitespace caption gives no tokens.
std::vector<std::string> tokenize(std::string_view caption);

// The caption of the left-right mirrored motion: swaps left <-> right, leftward(s) <->
// rightward(s), lefthand(ed) <-> righthand(ed), clockwise -> counterclockwise, and
// counterclockwise / counter-clockwise / anticlockwise / anti-clockwise -> clockwise, as whole
// words only ("leftover", "bright", "upright" are untouched; "left-handed" -> "right-handed").
// Everything else (spacing, punctuation, the case pattern of each replaced word: "Left" ->
// "Right", "LEFT" -> "RIGHT") is kept byte for byte. Note it cannot tell "right" = correct or
// "right away" from the direction; HumanML3D's own mirroring has the same limitation.
std::string mirror_left_right(std::string_view caption);

// HumanML3D's token field for a caption: space-separated `lemma/UPOS` pairs, e.g.
//   "A man kicks something or someone with his left leg."
//   -> "a/DET man/NOUN kick/VERB something/PRON or/CCONJ someone/PRON with/ADP his/DET left/ADJ leg/NOUN"
// It follows HumanML3D's process_text: hyphens are removed first ("t-pose" -> "tpose"), tokens
// that are not purely alphabetic (punctuation, digits, clitics like 's) are dropped, NOUN and
// VERB tokens are written as their lemma (except "left"), every other token as the lower-cased
// word.
//
// This is NOT spaCy: tags come from a built-in lexicon of the motion vocabulary (verbs of
// locomotion, sports, dance, gestures and daily actions with their irregular forms; body parts
// and other nouns with irregular plurals; directions; adjectives and adverbs of manner, speed and
// emotion; determiners, pronouns, prepositions, conjunctions, auxiliaries, number words) plus a
// few context rules (a word that is both noun and verb — "kick", "step", "turn" — is a NOUN after
// a determiner, adjective, number or preposition other than "to", else a VERB; left/right is ADJ
// before a noun, NOUN after a determiner, else ADV) and suffix rules for unknown words
// (-ly -> ADV; -ing/-ed/-s reduced to a known verb -> VERB; -ful/-ous/-ive/-al/-ic/-less -> ADJ;
// anything else -> the word as NOUN). Tags will differ from spaCy's on some sentences; it is
// meant for the T2M evaluator's POS one-hot, where occasional differences are tolerable.
std::string pos_tokens(std::string_view caption);

}  // namespace m23::text
