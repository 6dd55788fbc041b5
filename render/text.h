#pragma once
// Text in indexed images: a 3x5 pixel font (digits, the letters A-Z, lower case drawn as upper case,
// and . , - + = : ( ) / ; and space), each font pixel a square of `scale` pixels, glyphs 4 font pixels
// apart. What the preview's view labels and the loss plot's axes are written with.
#include <array>
#include <cstdint>
#include <string_view>

#include "render/render.h"

namespace m23::render {

// The glyph of `c` (5 rows top to bottom, 3 bits each, bit 2 = the left column), or null.
const std::array<uint8_t, 5>* glyph(char c);
// Pixels `text` takes across at `scale`.
int text_width(std::string_view text, int scale = 2);
// Draws `text` with its top-left corner at (x, y); pixels outside the image are skipped. A
// character without a glyph is an error naming it.
void draw_text(IndexedImage& image, int x, int y, std::string_view text, uint8_t color, int scale = 2);

}  // namespace m23::render
