#include "apps/train/loss_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "render/render.h"
#include "tensor/error.h"

namespace m23::apps {
namespace {

using render::IndexedImage;

void line(IndexedImage& im, int x0, int y0, int x1, int y1, uint8_t c) {
  const int dx = std::abs(x1 - x0), dy = -std::abs(y1 - y0), sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1;
  int err = dx + dy;
  for (;;) {
    if (x0 >= 0 && x0 < im.width && y0 >= 0 && y0 < im.height)
      im.pixels[static_cast<size_t>(y0) * static_cast<size_t>(im.width) + static_cast<size_t>(x0)] = c;
    if (x0 == x1 && y0 == y1) break;
    const int e2 = 2 * err;
    if (e2 >= dy) err += dy, x0 += sx;
    if (e2 <= dx) err += dx, y0 += sy;
  }
}

}  // namespace

void write_loss_plot(const std::filesystem::path& path, const std::vector<int64_t>& steps,
                     const std::vector<double>& losses, int width, int height) {
  M23_CHECK(steps.size() == losses.size() && !steps.empty(), "write_loss_plot: {} steps and {} losses",
            steps.size(), losses.size());
  std::vector<std::pair<double, double>> pts;
  for (size_t i = 0; i < steps.size(); ++i)
    if (losses[i] > 0 && std::isfinite(losses[i])) pts.emplace_back(double(steps[i]), std::log10(losses[i]));
  M23_CHECK(!pts.empty(), "write_loss_plot: no positive finite loss to plot");
  double x_lo = pts.front().first, x_hi = pts.back().first, y_lo = pts[0].second, y_hi = pts[0].second;
  for (const auto& [x, y] : pts) y_lo = std::min(y_lo, y), y_hi = std::max(y_hi, y);
  y_lo = std::floor(y_lo), y_hi = std::max(std::ceil(y_hi), y_lo + 1);
  if (x_hi <= x_lo) x_hi = x_lo + 1;
  IndexedImage im{
      width, height,
      std::vector<uint8_t>(static_cast<size_t>(width) * static_cast<size_t>(height), render::kBackground)};
  const int m = 20;
  auto px = [&](double x) { return m + static_cast<int>((x - x_lo) / (x_hi - x_lo) * (width - 2 * m)); };
  auto py = [&](double y) {
    return height - m - static_cast<int>((y - y_lo) / (y_hi - y_lo) * (height - 2 * m));
  };
  for (double d = y_lo; d <= y_hi + 1e-9; d += 1)
    line(im, m, py(d), width - m, py(d), render::kGrid);  // decades
  line(im, m, m, m, height - m, render::kGrid);
  for (size_t i = 1; i < pts.size(); ++i)
    line(im, px(pts[i - 1].first), py(pts[i - 1].second), px(pts[i].first), py(pts[i].second),
         render::kTrajectory);
  // Moving average over ~2% of the run, drawn on top.
  const size_t w = std::max<size_t>(1, pts.size() / 50);
  double acc = 0;
  std::vector<std::pair<double, double>> avg;
  for (size_t i = 0; i < pts.size(); ++i) {
    acc += pts[i].second;
    if (i >= w) acc -= pts[i - w].second;
    if (i + 1 >= w) avg.emplace_back(pts[i].first, acc / double(w));
  }
  for (size_t i = 1; i < avg.size(); ++i)
    line(im, px(avg[i - 1].first), py(avg[i - 1].second), px(avg[i].first), py(avg[i].second),
         render::kRight);
  render::write_png(path, im);
}

}  // namespace m23::apps
