// Tokenizer and left/right mirroring of captions (text/tokenize.h).
#include "text/tokenize.h"

#include <array>
#include <cstddef>

namespace m23::text {
namespace {

// Letters in the ASCII sense plus any byte >= 0x80 (parts of UTF-8 sequences): kept in words.
bool is_letter(unsigned char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c >= 0x80; }
bool is_digit(unsigned char c) { return c >= '0' && c <= '9'; }
bool is_word_char(unsigned char c) { return is_letter(c) || is_digit(c); }
bool is_space(unsigned char c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}
char lower(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }
char upper(char c) { return (c >= 'a' && c <= 'z') ? static_cast<char>(c - 'a' + 'A') : c; }

std::string lowered(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = lower(c);
  return out;
}

// Byte at i of s as unsigned, or 0 past either end (so look-ahead/behind needs no bounds checks).
unsigned char at(std::string_view s, size_t i) { return i < s.size() ? static_cast<unsigned char>(s[i]) : 0; }

// The clitics split off a word after an apostrophe ("man's" -> man 's); "n't" takes the n along.
bool is_clitic(std::string_view lower_tail) {
  static constexpr std::array<std::string_view, 7> kClitics = {"s", "t", "re", "ve", "ll", "d", "m"};
  for (std::string_view c : kClitics)
    if (lower_tail == c) return true;
  return false;
}

}  // namespace

std::vector<std::string> tokenize(std::string_view s) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i < s.size()) {
    const unsigned char c = at(s, i);
    if (is_space(c)) {
      ++i;
      continue;
    }
    if (!is_word_char(c)) {
      out.emplace_back(1, lower(static_cast<char>(c)));
      ++i;
      continue;
    }
    // A word: word chars, inner hyphens between word chars, decimal points between digits.
    size_t j = i;
    while (j < s.size()) {
      const unsigned char d = at(s, j);
      if (is_word_char(d)) {
        ++j;
      } else if (d == '-' && j > i && is_word_char(at(s, j - 1)) && is_word_char(at(s, j + 1))) {
        ++j;
      } else if (d == '.' && j > i && is_digit(at(s, j - 1)) && is_digit(at(s, j + 1))) {
        ++j;
      } else {
        break;
      }
    }
    std::string word = lowered(s.substr(i, j - i));
    // An apostrophe followed by a clitic: split it off (with the "n" of "n't").
    if (at(s, j) == '\'' && is_word_char(at(s, j + 1))) {
      size_t k = j + 1;
      while (k < s.size() && is_letter(at(s, k))) ++k;
      const std::string tail = lowered(s.substr(j + 1, k - j - 1));
      if (is_clitic(tail) && (k >= s.size() || !is_word_char(at(s, k)))) {
        if (tail == "t" && word.size() > 1 && word.back() == 'n') {
          word.pop_back();
          out.push_back(word);
          out.push_back("n't");
        } else {
          out.push_back(word);
          out.push_back("'" + tail);
        }
        i = k;
        continue;
      }
    }
    out.push_back(std::move(word));
    i = j;
  }
  return out;
}

namespace {

// Applies the case pattern of `original` to the lower-case replacement: all upper -> all upper,
// first letter upper -> capitalised, otherwise lower.
std::string with_case_of(std::string_view original, std::string_view replacement) {
  bool any_lower = false, any_upper = false;
  for (char c : original) {
    any_lower |= (c >= 'a' && c <= 'z');
    any_upper |= (c >= 'A' && c <= 'Z');
  }
  std::string out(replacement);
  if (any_upper && !any_lower && original.size() > 1) {
    for (char& c : out) c = upper(c);
  } else if (!original.empty() && original[0] >= 'A' && original[0] <= 'Z') {
    out[0] = upper(out[0]);
  }
  return out;
}

// The mirrored form of a lower-case word, or "" if it has none.
std::string_view mirrored_word(std::string_view w) {
  struct Pair {
    std::string_view from, to;
  };
  static constexpr std::array<Pair, 16> kPairs = {{
      {"left", "right"},
      {"right", "left"},
      {"leftward", "rightward"},
      {"rightward", "leftward"},
      {"leftwards", "rightwards"},
      {"rightwards", "leftwards"},
      {"lefthand", "righthand"},
      {"righthand", "lefthand"},
      {"lefthanded", "righthanded"},
      {"righthanded", "lefthanded"},
      {"leftmost", "rightmost"},
      {"rightmost", "leftmost"},
      {"clockwise", "counterclockwise"},
      {"counterclockwise", "clockwise"},
      {"anticlockwise", "clockwise"},
      {"widdershins", "clockwise"},
  }};
  for (const Pair& p : kPairs)
    if (w == p.from) return p.to;
  return {};
}

}  // namespace

std::string mirror_left_right(std::string_view s) {
  std::string out;
  out.reserve(s.size() + 8);
  size_t i = 0;
  while (i < s.size()) {
    if (!is_letter(at(s, i))) {
      out.push_back(s[i++]);
      continue;
    }
    size_t j = i;
    while (j < s.size() && is_letter(at(s, j))) ++j;
    // A word directly touching a digit ("left2") is not a whole word; keep it.
    if ((i > 0 && is_digit(at(s, i - 1))) || is_digit(at(s, j))) {
      out.append(s.substr(i, j - i));
      i = j;
      continue;
    }
    const std::string_view word = s.substr(i, j - i);
    const std::string low = lowered(word);
    // "counter-clockwise" / "anti-clockwise" (any case): one word spelled with a hyphen.
    if ((low == "counter" || low == "anti") && at(s, j) == '-') {
      size_t k = j + 1;
      while (k < s.size() && is_letter(at(s, k))) ++k;
      if (lowered(s.substr(j + 1, k - j - 1)) == "clockwise" && !is_digit(at(s, k))) {
        out += with_case_of(word, "clockwise");
        i = k;
        continue;
      }
    }
    const std::string_view to = mirrored_word(low);
    if (to.empty()) {
      out.append(word);
    } else {
      out += with_case_of(word, to);
    }
    i = j;
  }
  return out;
}

}  // namespace m23::text
