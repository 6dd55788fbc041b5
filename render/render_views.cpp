#include "render/render_views.h"
#include "render/text.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>

#include "geometry/skeleton.h"
#include "render/render_canvas.h"
#include "tensor/error.h"

namespace m23::render {
namespace {

using detail::Canvas;

constexpr int64_t kPoints = 22;  // 21 local joints + the next-root point
constexpr int64_t kNextRoot = 21;

// The views as floats, checked: (1 <= V <= 16, F >= 1, 22, 2), finite.
struct ViewSet {
  std::vector<float> p;  // (V, F, 22, 2)
  int64_t V = 0, F = 0;
  float x(int64_t v, int64_t f, int64_t q) const {
    return p[static_cast<size_t>(((v * F + f) * kPoints + q) * 2)];
  }
  float y(int64_t v, int64_t f, int64_t q) const {
    return p[static_cast<size_t>(((v * F + f) * kPoints + q) * 2 + 1)];
  }
};

ViewSet view_set(const Tensor& views, const char* op) {
  M23_CHECK(views.defined() && views.ndim() == 4 && views.size(0) >= 1 && views.size(0) <= 16 &&
                views.size(1) >= 1 && views.size(2) == kPoints && views.size(3) == 2,
            "{}: views must be (1 <= V <= 16, F >= 1, 22, 2), got {}", op,
            views.defined() ? fmt::format("{}", views.shape()) : "undefined");
  ViewSet s;
  s.V = views.size(0);
  s.F = views.size(1);
  s.p = views.to_vector();
  for (size_t i = 0; i < s.p.size(); ++i)
    M23_CHECK(std::isfinite(s.p[i]), "{}: views: point {} of frame {} of view {} is not finite", op,
              (i / 2) % kPoints, (i / 2 / kPoints) % static_cast<size_t>(s.F),
              i / 2 / kPoints / static_cast<size_t>(s.F));
  return s;
}

void check_panel(const ViewPanelOptions& o, const char* op) {
  M23_CHECK(o.size >= 32 && o.size <= 4096, "{}: view panel size {} must be 32..4096 pixels", op, o.size);
  M23_CHECK(o.line_width >= 1 && o.line_width <= o.size / 16, "{}: view panel line width {} must be 1..{}",
            op, o.line_width, o.size / 16);
  M23_CHECK(o.next_root_frames >= 0 && o.next_root_frames <= 1000, "{}: next_root_frames {} must be 0..1000",
            op, o.next_root_frames);
}

double joint_radius(const ViewPanelOptions& o) { return 0.5 * o.line_width + 1; }

std::vector<double> scales_of(const ViewSet& s, const ViewPanelOptions& o) {
  // The joints' extent from the root (at the centre); the margin keeps the line and joint dots in.
  const double room = 0.5 * o.size - std::ceil(joint_radius(o)) - 2;
  std::vector<double> out;
  for (int64_t v = 0; v < s.V; ++v) {
    double r = 0;
    for (int64_t f = 0; f < s.F; ++f)
      for (int64_t q = 0; q < kNextRoot; ++q)
        r = std::max(
            {r, std::abs(static_cast<double>(s.x(v, f, q))), std::abs(static_cast<double>(s.y(v, f, q)))});
    out.push_back(room / std::max(r, 1e-6));
  }
  return out;
}

void draw_border(Canvas& cv, uint8_t color) {
  for (int x = 0; x < cv.width(); ++x) cv.put(x, 0, color), cv.put(x, cv.height() - 1, color);
  for (int y = 0; y < cv.height(); ++y) cv.put(0, y, color), cv.put(cv.width() - 1, y, color);
}

IndexedImage panel_of(const ViewSet& s, int64_t v, int64_t f, double scale, const ViewPanelOptions& o) {
  IndexedImage img = detail::blank_image(o.size, o.size);
  Canvas cv(img, 0, 0, o.size, o.size);
  if (o.frame) draw_border(cv, kGrid);
  if (o.label) draw_text(img, 4, 4, fmt::format("V{}", v), kSpine);  // inside the canvas at (0, 0)
  const auto px = [&](int64_t q) {
    // Point q of the local motion; q = -1 is the root.
    return q < 0 ? view_panel_pixel(0, 0, scale, o) : view_panel_pixel(s.x(v, f, q), s.y(v, f, q), scale, o);
  };
  const std::array<double, 2> root = px(-1);
  if (o.next_root_frames > 0) {
    const double k = o.next_root_frames;
    const std::array<double, 2> end =
        view_panel_pixel(k * s.x(v, f, kNextRoot), k * s.y(v, f, kNextRoot), scale, o);
    cv.line(root, end, 0.5, kTrajectory);
    cv.dot(end[0], end[1], 1.5, kTrajectory);
  }
  // Joint j > 0 is local point j - 1. The spine first, the limbs over it.
  const double r = 0.5 * o.line_width;
  const auto& chains = geometry::smpl22().chains;
  for (size_t c : {size_t{2}, size_t{0}, size_t{1}, size_t{3}, size_t{4}}) {
    const auto& ch = chains[c];
    for (size_t k = 0; k + 1 < ch.size(); ++k) {
      const auto a = px(ch[k] - 1), b = px(ch[k + 1] - 1);
      cv.line(a, b, r, detail::chain_color(c));
    }
  }
  for (int64_t q = -1; q < kNextRoot; ++q) {
    const auto p = px(q);
    cv.dot(p[0], p[1], joint_radius(o), kJoint);
  }
  return img;
}

IndexedImage compose(const PreviewLayout& L, const IndexedImage& scene, const ViewSet& s, int64_t f,
                     const std::vector<double>& scales, const ViewPanelOptions& o) {
  IndexedImage img = detail::blank_image(L.width, L.height);
  detail::blit(img, scene, 0, 0);
  Canvas cv(img, 0, 0, L.scene_width, L.scene_height);
  draw_text(img, 4, 4, "3D", kSpine);
  for (int64_t v = 0; v < s.V; ++v) {
    const auto& at = L.panels[static_cast<size_t>(v)];
    detail::blit(img, panel_of(s, v, f, scales[static_cast<size_t>(v)], o), at[0], at[1]);
  }
  return img;
}

ViewSet checked_views(const Tensor& joints, const Tensor& views, const PreviewOptions& o, const char* op) {
  check_panel(o.panel, op);
  M23_CHECK(joints.defined() && joints.ndim() == 3, "{}: joints must be (F, 22, 3), got {}", op,
            joints.defined() ? fmt::format("{}", joints.shape()) : "undefined");
  ViewSet s = view_set(views, op);
  M23_CHECK(s.F == joints.size(0), "{}: the views have {} frames, the joints {}", op, s.F, joints.size(0));
  return s;
}

}  // namespace

std::array<double, 2> view_panel_pixel(double x, double y, double scale, const ViewPanelOptions& o) {
  return {0.5 * o.size + scale * x, 0.5 * o.size + scale * y};
}

std::vector<double> view_panel_scales(const Tensor& views, const ViewPanelOptions& o) {
  check_panel(o, "view_panel_scales");
  return scales_of(view_set(views, "view_panel_scales"), o);
}

IndexedImage render_view_panel(const Tensor& views, int view, int64_t frame, const ViewPanelOptions& o) {
  check_panel(o, "render_view_panel");
  const ViewSet s = view_set(views, "render_view_panel");
  M23_CHECK(view >= 0 && view < s.V, "render_view_panel: view {} outside 0..{}", view, s.V - 1);
  M23_CHECK(frame >= 0 && frame < s.F, "render_view_panel: frame {} outside 0..{}", frame, s.F - 1);
  return panel_of(s, view, frame, scales_of(s, o)[static_cast<size_t>(view)], o);
}

PreviewLayout preview_layout(int views, const PreviewOptions& o) {
  M23_CHECK(views >= 1 && views <= 16, "preview_layout: views {} must be 1..16", views);
  check_panel(o.panel, "preview_layout");
  PreviewLayout L;
  L.scene_width = o.scene.width * o.scene.views;
  L.scene_height = o.scene.height;
  L.columns = 1;
  while (L.columns * L.columns < views) ++L.columns;  // ceil(sqrt(V))
  L.rows = (views + L.columns - 1) / L.columns;
  L.width = L.scene_width + L.columns * o.panel.size;
  L.height = std::max(L.scene_height, L.rows * o.panel.size);
  for (int v = 0; v < views; ++v)
    L.panels.push_back({L.scene_width + (v % L.columns) * o.panel.size, (v / L.columns) * o.panel.size});
  return L;
}

IndexedImage render_preview_frame(const Tensor& joints, const Tensor& views, int64_t frame,
                                  const PreviewOptions& o) {
  const ViewSet s = checked_views(joints, views, o, "render_preview_frame");
  M23_CHECK(frame >= 0 && frame < s.F, "render_preview_frame: frame {} outside 0..{}", frame, s.F - 1);
  const PreviewLayout L = preview_layout(static_cast<int>(s.V), o);
  return compose(L, render_frame(joints, frame, o.scene), s, frame, scales_of(s, o.panel), o.panel);
}

std::vector<IndexedImage> render_preview_frames(const Tensor& joints, const Tensor& views,
                                                const PreviewOptions& o) {
  const ViewSet s = checked_views(joints, views, o, "render_preview_frames");
  const PreviewLayout L = preview_layout(static_cast<int>(s.V), o);
  const uint64_t bytes =
      static_cast<uint64_t>(s.F) * static_cast<uint64_t>(L.width) * static_cast<uint64_t>(L.height);
  M23_CHECK(
      bytes <= kMaxRenderBytes,
      "render_preview_frames: {} frames of {}x{} pixels would take {} MiB, more than the {} MiB a render may "
      "use: a shorter motion, or no preview",
      s.F, L.width, L.height, bytes >> 20, kMaxRenderBytes >> 20);
  const std::vector<double> scales = scales_of(s, o.panel);
  std::vector<IndexedImage> frames = render_frames(joints, o.scene);
  for (int64_t f = 0; f < s.F; ++f)
    frames[static_cast<size_t>(f)] = compose(L, frames[static_cast<size_t>(f)], s, f, scales, o.panel);
  return frames;
}

void render_preview(const Tensor& joints, const Tensor& views, const std::filesystem::path& path,
                    const PreviewOptions& o, int64_t png_frame) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".gif") {
    write_gif(path, render_preview_frames(joints, views, o), o.scene.fps);
  } else if (ext == ".png") {
    if (png_frame >= 0) {
      write_png(path, render_preview_frame(joints, views, png_frame, o));
    } else {
      const std::vector<IndexedImage> all = render_preview_frames(joints, views, o);
      std::vector<IndexedImage> cells;
      for (int64_t f : contact_sheet_frames(static_cast<int64_t>(all.size()), 6))
        cells.push_back(all[static_cast<size_t>(f)]);
      write_png(path, contact_sheet(cells, 2));
    }
  } else {
    throw Error(
        fmt::format("render_preview: {}: unknown image type '{}' (use .gif or .png)", path.string(), ext));
  }
}

}  // namespace m23::render
