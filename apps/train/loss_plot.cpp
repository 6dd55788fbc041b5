#include "apps/train/loss_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>

#include <fmt/format.h>

#include "render/render.h"
#include "render/text.h"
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

// Round tick spacing for a span: 1, 2 or 5 times a power of ten, giving about `target` ticks.
double nice_step(double span, int target) {
  const double raw = span / target, p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0})
    if (m * p >= raw) return m * p;
  return 10 * p;
}

std::string decade_label(double d) {  // 10^d
  const int e = static_cast<int>(std::lround(d));
  if (e >= 0 && e <= 4) return fmt::format("{}", static_cast<long long>(std::lround(std::pow(10.0, e))));
  if (e < 0 && e >= -4) return fmt::format("{:.{}f}", std::pow(10.0, e), -e);
  return fmt::format("1E{}", e);
}

}  // namespace

void write_loss_plot(const std::filesystem::path& path, const std::vector<int64_t>& steps,
                     const std::vector<double>& losses, int width, int height) {
  M23_CHECK(steps.size() == losses.size() && !steps.empty(), "write_loss_plot: {} steps and {} losses",
            steps.size(), losses.size());
  M23_CHECK(width >= 240 && height >= 160 && width <= 4096 && height <= 4096,
            "write_loss_plot: size {}x{} must be 240..4096 x 160..4096", width, height);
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
  // Margins: tick labels and the axis title left, tick labels and the axis title below, the title above.
  const int left = 64, right = 16, top = 28, bottom = 44;
  auto px = [&](double x) {
    return left + static_cast<int>((x - x_lo) / (x_hi - x_lo) * (width - left - right));
  };
  auto py = [&](double y) {
    return height - bottom - static_cast<int>((y - y_lo) / (y_hi - y_lo) * (height - top - bottom));
  };
  // y: a grid line and a label per decade of the loss (log scale).
  for (double d = y_lo; d <= y_hi + 1e-9; d += 1) {
    line(im, left, py(d), width - right, py(d), render::kGrid);
    const std::string l = decade_label(d);
    render::draw_text(im, left - 6 - render::text_width(l), py(d) - 5, l, render::kSpine);
  }
  // x: round steps, a tick and a label each; the first and last step of the run are in the title.
  const double dx = nice_step(x_hi - x_lo, 6);
  for (double x = std::ceil(x_lo / dx) * dx; x <= x_hi + 1e-9; x += dx) {
    line(im, px(x), height - bottom, px(x), height - bottom + 4, render::kSpine);
    const std::string l = fmt::format("{}", static_cast<long long>(std::llround(x)));
    render::draw_text(im, px(x) - render::text_width(l) / 2, height - bottom + 8, l, render::kSpine);
  }
  line(im, left, top, left, height - bottom, render::kSpine);
  line(im, left, height - bottom, width - right, height - bottom, render::kSpine);
  render::draw_text(im, left + (width - left - right - render::text_width("STEP")) / 2, height - 16, "STEP",
                    render::kSpine);
  render::draw_text(im, 4, top - 20, "LOSS (LOG)", render::kSpine);
  const std::string title =
      fmt::format("STEPS {}-{}, {} ROWS; MOVING MEAN IN RED", static_cast<long long>(steps.front()),
                  static_cast<long long>(steps.back()), steps.size());
  render::draw_text(im, std::max(left, width - right - render::text_width(title)), top - 20, title,
                    render::kSpine);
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
