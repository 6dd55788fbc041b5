#pragma once
// Internal to the renderers (geometry/render.cpp, geometry/render_views.cpp): drawing on a
// rectangle of an IndexedImage (everything outside it is clipped), the SMPL-22 chain colours, and
// copying one image into another.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>

#include "render/render.h"
#include "tensor/error.h"

namespace m23::render::detail {

// Draws into the w x h rectangle of `img` at (x0, y0); coordinates are relative to it.
class Canvas {
 public:
  Canvas(IndexedImage& img, int x0, int y0, int w, int h) : img_(img), x0_(x0), y0_(y0), w_(w), h_(h) {}
  void dot(double x, double y, double r, uint8_t c) {
    const int r2 = static_cast<int>(std::ceil(r));
    const int xi = static_cast<int>(std::lround(x)), yi = static_cast<int>(std::lround(y));
    for (int dy = -r2; dy <= r2; ++dy)
      for (int dx = -r2; dx <= r2; ++dx)
        if (dx * dx + dy * dy <= r * r + 0.25) put(xi + dx, yi + dy, c);
  }
  void line(std::array<double, 2> a, std::array<double, 2> b, double r, uint8_t c) {
    const double len = std::hypot(b[0] - a[0], b[1] - a[1]);
    if (!(len < 100000)) return;  // far outside the image (or not finite): skip, never hang
    const int steps = std::max(1, static_cast<int>(std::ceil(len)));
    for (int i = 0; i <= steps; ++i) {
      const double t = static_cast<double>(i) / steps;
      dot(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), r, c);
    }
  }
  void put(int x, int y, uint8_t c) {
    if (x < 0 || x >= w_ || y < 0 || y >= h_ || x0_ + x >= img_.width || y0_ + y >= img_.height) return;
    img_.pixels[static_cast<size_t>(y0_ + y) * static_cast<size_t>(img_.width) +
                static_cast<size_t>(x0_ + x)] = c;
  }
  int width() const { return w_; }
  int height() const { return h_; }

 private:
  IndexedImage& img_;
  int x0_, y0_, w_, h_;
};

// Chains of smpl22(): 0 right leg, 1 left leg, 2 spine, 3 right arm, 4 left arm.
inline uint8_t chain_color(size_t chain) {
  return chain == 2 ? kSpine : (chain == 0 || chain == 3) ? kRight : kLeft;
}

// A w x h image of the background colour.
inline IndexedImage blank_image(int w, int h) {
  IndexedImage img{w, h, {}};
  img.pixels.assign(static_cast<size_t>(w) * static_cast<size_t>(h), kBackground);
  return img;
}

// Copies `src` into `dst` with its top-left corner at (x, y); it must fit.
inline void blit(IndexedImage& dst, const IndexedImage& src, int x, int y) {
  M23_CHECK(x >= 0 && y >= 0 && x + src.width <= dst.width && y + src.height <= dst.height,
            "render: a {}x{} image does not fit at ({}, {}) in {}x{}", src.width, src.height, x, y, dst.width,
            dst.height);
  for (int r = 0; r < src.height; ++r)
    std::memcpy(
        &dst.pixels[static_cast<size_t>(y + r) * static_cast<size_t>(dst.width) + static_cast<size_t>(x)],
        &src.pixels[static_cast<size_t>(r) * static_cast<size_t>(src.width)], static_cast<size_t>(src.width));
}

}  // namespace m23::render::detail
