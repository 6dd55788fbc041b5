#include "render/text.h"

#include <fmt/format.h>

#include <cctype>

#include "tensor/error.h"

namespace m23::render {

const std::array<uint8_t, 5>* glyph(char c) {
  static const std::array<uint8_t, 5> digits[10] = {
      {7, 5, 5, 5, 7}, {2, 6, 2, 2, 7}, {7, 1, 7, 4, 7}, {7, 1, 7, 1, 7}, {5, 5, 7, 1, 1},
      {7, 4, 7, 1, 7}, {7, 4, 7, 5, 7}, {7, 1, 1, 1, 1}, {7, 5, 7, 5, 7}, {7, 5, 7, 1, 7}};
  static const std::array<uint8_t, 5> letters[26] = {
      {2, 5, 7, 5, 5}, {6, 5, 6, 5, 6}, {3, 4, 4, 4, 3}, {6, 5, 5, 5, 6}, {7, 4, 6, 4, 7},  // A-E
      {7, 4, 6, 4, 4}, {3, 4, 5, 5, 3}, {5, 5, 7, 5, 5}, {7, 2, 2, 2, 7}, {1, 1, 1, 5, 2},  // F-J
      {5, 5, 6, 5, 5}, {4, 4, 4, 4, 7}, {5, 7, 7, 5, 5}, {6, 5, 5, 5, 5}, {2, 5, 5, 5, 2},  // K-O
      {6, 5, 6, 4, 4}, {2, 5, 5, 6, 3}, {6, 5, 6, 5, 5}, {3, 4, 2, 1, 6}, {7, 2, 2, 2, 2},  // P-T
      {5, 5, 5, 5, 7}, {5, 5, 5, 5, 2}, {5, 5, 7, 7, 5}, {5, 5, 2, 5, 5}, {5, 5, 2, 2, 2},  // U-Y
      {7, 1, 2, 4, 7}};                                                                     // Z
  struct Sym {
    char c;
    std::array<uint8_t, 5> g;
  };
  static const Sym symbols[] = {{'.', {0, 0, 0, 0, 2}}, {',', {0, 0, 0, 2, 4}}, {'-', {0, 0, 7, 0, 0}},
                                {'+', {0, 2, 7, 2, 0}}, {'=', {0, 7, 0, 7, 0}}, {':', {0, 2, 0, 2, 0}},
                                {';', {0, 2, 0, 2, 4}}, {'(', {1, 2, 2, 2, 1}}, {')', {4, 2, 2, 2, 4}},
                                {'/', {1, 1, 2, 4, 4}}, {' ', {0, 0, 0, 0, 0}}};
  if (c >= '0' && c <= '9') return &digits[c - '0'];
  const int u = std::toupper(static_cast<unsigned char>(c));
  if (u >= 'A' && u <= 'Z') return &letters[u - 'A'];
  for (const Sym& s : symbols)
    if (s.c == c) return &s.g;
  return nullptr;
}

int text_width(std::string_view text, int scale) {
  return text.empty() ? 0 : static_cast<int>(text.size()) * 4 * scale - scale;
}

void draw_text(IndexedImage& image, int x, int y, std::string_view text, uint8_t color, int scale) {
  M23_CHECK(scale >= 1 && scale <= 16, "draw_text: scale {} must be 1..16", scale);
  for (char c : text) {
    const auto* g = glyph(c);
    M23_CHECK(g != nullptr, "render: no glyph for '{}'", c);
    for (int r = 0; r < 5; ++r)
      for (int col = 0; col < 3; ++col)
        if (((*g)[static_cast<size_t>(r)] >> (2 - col)) & 1)
          for (int dy = 0; dy < scale; ++dy)
            for (int dx = 0; dx < scale; ++dx) {
              const int px = x + col * scale + dx, py = y + r * scale + dy;
              if (px >= 0 && px < image.width && py >= 0 && py < image.height)
                image.pixels[static_cast<size_t>(py) * static_cast<size_t>(image.width) +
                             static_cast<size_t>(px)] = color;
            }
    x += 4 * scale;
  }
}

}  // namespace m23::render
