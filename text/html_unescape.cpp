#include "text/html_unescape.h"

#include <algorithm>
#include <cstdint>
#include <iterator>

#include "text/utf8.h"

namespace m23::text {

namespace {

struct Entity {
  const char* name;
  const char* value;  // UTF-8
};
constexpr Entity kEntities[] = {
#include "text/html5_entities.inc"
};

struct CharRef {
  uint32_t number;
  const char* value;  // UTF-8
};
#include "text/html_charrefs.inc"

// The table's value for an ASCII-or-not name, or null. Names compare as UTF-8 bytes (the order
// the generator sorted them in).
const char* lookup(std::u32string_view name) {
  std::string key;
  for (char32_t c : name) {
    if (c >= 0x80) return nullptr;  // every name in the table is ASCII
    key.push_back(static_cast<char>(c));
  }
  const auto it =
      std::lower_bound(std::begin(kEntities), std::end(kEntities), key,
                       [](const Entity& e, const std::string& k) { return std::string_view(e.name) < k; });
  return it != std::end(kEntities) && key == it->name ? it->value : nullptr;
}

void numeric(std::u32string& out, uint64_t num) {
  for (const CharRef& r : kInvalidCharrefs)
    if (r.number == num) {
      out += to_utf32(r.value);
      return;
    }
  if ((num >= 0xD800 && num <= 0xDFFF) || num > 0x10FFFF) {
    out.push_back(U'\uFFFD');
    return;
  }
  for (uint32_t c : kInvalidCodepoints)
    if (c == num) return;
  out.push_back(static_cast<char32_t>(num));
}

bool is_digit(char32_t c) { return c >= '0' && c <= '9'; }
bool is_hex(char32_t c) { return is_digit(c) || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F'); }
int hex_value(char32_t c) {
  return is_digit(c) ? static_cast<int>(c - '0') : static_cast<int>((c | 0x20) - 'a' + 10);
}

}  // namespace

std::u32string html_unescape(std::u32string_view s) {
  std::u32string out;
  out.reserve(s.size());
  size_t i = 0;
  while (i < s.size()) {
    if (s[i] != U'&') {
      out.push_back(s[i++]);
      continue;
    }
    const size_t start = i + 1;
    // &#NNN;? and &#xHH;?
    if (start < s.size() && s[start] == U'#') {
      size_t j = start + 1;
      const bool hex = j < s.size() && (s[j] == U'x' || s[j] == U'X');
      if (hex) ++j;
      const size_t digits = j;
      uint64_t num = 0;
      while (j < s.size() && (hex ? is_hex(s[j]) : is_digit(s[j]))) {
        num = num * (hex ? 16 : 10) +
              static_cast<uint64_t>(hex ? hex_value(s[j]) : static_cast<int>(s[j] - '0'));
        if (num > 0x110000) num = 0x110000;  // past U+10FFFF: all give U+FFFD
        ++j;
      }
      if (j > digits) {
        if (j < s.size() && s[j] == U';') ++j;
        numeric(out, num);
        i = j;
        continue;
      }
      out.push_back(s[i++]);  // "&#" without digits: left as it is
      continue;
    }
    // &name;? : up to 32 characters other than \t \n \f space < & # ;
    size_t j = start;
    while (j < s.size() && j - start < 32 && s[j] != U'\t' && s[j] != U'\n' && s[j] != U'\f' &&
           s[j] != U' ' && s[j] != U'<' && s[j] != U'&' && s[j] != U'#' && s[j] != U';')
      ++j;
    if (j == start) {
      out.push_back(s[i++]);
      continue;
    }
    if (j < s.size() && s[j] == U';') ++j;
    const std::u32string_view name = s.substr(start, j - start);
    if (const char* v = lookup(name)) {
      out += to_utf32(v);
      i = j;
      continue;
    }
    // The longest prefix (at least 2 characters) that is a name.
    bool found = false;
    for (size_t x = name.size() - 1; x > 1; --x)
      if (const char* v = lookup(name.substr(0, x))) {
        out += to_utf32(v);
        out.append(name.substr(x));
        found = true;
        break;
      }
    if (!found) {
      out.push_back(U'&');
      out.append(name);
    }
    i = j;
  }
  return out;
}

}  // namespace m23::text
