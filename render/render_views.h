#pragma once
// The preview of a sampled motion: the 3D skeleton over a ground grid with its trajectory
// (geometry/render.h) beside the V generated 2D views, one panel each, as an animated GIF or a PNG.
//
// 2D views: (V, F, 22, 2), the box-normalised local motion of SPEC §1 (geometry/local_motion.h):
// point p < 21 is joint p + 1 relative to the root, point 21 the next-root offset. Their axes are
// the cameras' image axes (geometry/camera.h, OpenCV: x right, y down), so a standing person's head
// has a smaller y than its feet; the panels draw (x, y) as they are, y down, and people stand
// upright.
//
// A view panel (size x size): the stick figure along the SMPL-22 chains in the colours of the 3D
// figure (left blue, right red, spine dark) about the root, which stays at the panel centre; one
// scale per view that fits all its frames' joints into the panel; the next-root offset as a line
// from the root in the trajectory colour, `next_root_frames` times as long (where the root would
// be after that many frames); a thin frame and the label "V<v>" (v = the view's index in the
// tensor) in the top-left corner.
//
// Layout: the 3D panel (scene.width · scene.views by scene.height, labelled "3D") at the left,
// the view panels to its right in a grid of columns = ceil(sqrt(V)) and rows = ceil(V / columns),
// view v at column v % columns, row v / columns; both top-aligned, the picture as high as the
// higher of the two. V = 4 with the defaults: 320x320 + 2x2 of 160x160 = 640x320.
#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "render/render.h"
#include "tensor/tensor.h"

namespace m23::render {

struct ViewPanelOptions {
  int size = 160;             // pixels, square
  int line_width = 2;         // pixels
  int next_root_frames = 10;  // length of the next-root line in frames of root motion; 0: not drawn
  bool frame = true, label = true;
};

struct PreviewOptions {
  RenderOptions scene;  // the 3D panel (320x320, one view, by default); its fps times the GIF
  ViewPanelOptions panel;
};

// Pixels per normalised unit of each view of `views` (V, F, 22, 2): the largest |x| or |y| of its
// 21 joints over all frames lands just inside the panel (the line width and joint dots included).
std::vector<double> view_panel_scales(const Tensor& views, const ViewPanelOptions& options);
// Where a point (x, y) of a view with that scale is drawn in its panel (pixels, y down).
std::array<double, 2> view_panel_pixel(double x, double y, double scale, const ViewPanelOptions& options);

// Frame f of view v, as its panel.
IndexedImage render_view_panel(const Tensor& views, int view, int64_t frame, const ViewPanelOptions& options);

struct PreviewLayout {
  int width = 0, height = 0;
  int scene_width = 0, scene_height = 0;  // the 3D panel at (0, 0)
  int columns = 0, rows = 0;
  std::vector<std::array<int, 2>> panels;  // (V) top-left corner of each view panel
};
PreviewLayout preview_layout(int views, const PreviewOptions& options);

// joints (F, 22, 3) and their views (V, F, 22, 2) -> frame f of the preview, or all F frames.
IndexedImage render_preview_frame(const Tensor& joints, const Tensor& views, int64_t frame,
                                  const PreviewOptions& options);
std::vector<IndexedImage> render_preview_frames(const Tensor& joints, const Tensor& views,
                                                const PreviewOptions& options);

// Writes the preview to `path`: ".gif" every frame (at scene.fps); ".png" frame `png_frame` or, when
// it is negative, a contact sheet of 6 frames in 2 columns. Other extensions are an error; nothing
// is written on error.
void render_preview(const Tensor& joints, const Tensor& views, const std::filesystem::path& path,
                    const PreviewOptions& options, int64_t png_frame = -1);

}  // namespace m23::render
