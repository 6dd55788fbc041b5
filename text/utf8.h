#pragma once
// UTF-8 validation (RFC 3629): the byte offset of the first sequence that is not well-formed UTF-8
// (a stray continuation byte, a truncated sequence, an overlong form, a surrogate, a code point past
// U+10FFFF, the bytes 0xC0, 0xC1, 0xF5-0xFF), so that text is refused where it enters m23 (a
// prompt, a caption file) instead of failing later in a JSON writer.
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

namespace m23::text {

std::optional<size_t> invalid_utf8_at(std::string_view s);

// Throws "<what>: invalid UTF-8 at byte <k> (<hex bytes>)" unless `s` is valid UTF-8.
void check_utf8(std::string_view s, std::string_view what);

// Code points <-> UTF-8. to_utf32 expects valid UTF-8 (check_utf8 first; it does not validate).
std::u32string to_utf32(std::string_view valid_utf8);
void append_utf8(std::string& out, char32_t c);
std::string to_utf8(std::u32string_view s);

}  // namespace m23::text
