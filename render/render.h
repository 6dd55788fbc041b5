#pragma once
// Pictures of motion for people: a stick figure along the SMPL-22 kinematic chains (left side
// blue, right side red, spine dark), a ground grid on y = 0, the root's trajectory on the floor
// and a progress bar, seen by orthographic cameras around the clip (several views side by side).
// Written as an animated GIF (giflib) or a PNG (libpng) of one frame or a contact sheet.
//
// Views: view v looks from azimuth azimuth_deg + v · 360 / views about +y and elevation
// elevation_deg; view 0 with azimuth 0 looks from +z, at the front of a HumanML3D clip (frame 0
// faces +z). With `follow` (the default) the camera follows the root over the floor, the grid and
// trajectory move under the figure and one scale fits every pose of the clip; otherwise it looks at
// the centre of the clip's bounding box and fits the whole clip.
#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "tensor/tensor.h"

namespace m23::render {

struct RenderOptions {
  int width = 320, height = 320;  // pixels per view
  int views = 1;                  // side by side
  double azimuth_deg = 0, elevation_deg = 15;
  double fps = 20;     // GIF frame timing (HumanML3D's rate)
  int line_width = 3;  // pixels
  bool figure = true, grid = true, trajectory = true;
  bool follow = true;  // camera follows the root
};

// An image whose pixels index render_palette().
struct IndexedImage {
  int width = 0, height = 0;
  std::vector<uint8_t> pixels;  // (height, width), row-major
  uint8_t at(int x, int y) const {
    return pixels[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)];
  }
};

enum RenderColor : uint8_t { kBackground = 0, kGrid, kTrajectory, kSpine, kLeft, kRight, kJoint, kBar };
// 16 RGB entries (the unused ones black).
const std::array<std::array<uint8_t, 3>, 16>& render_palette();

// The camera of one view for a whole clip: world point -> pixel (x right, y down) in that view.
struct RenderCamera {
  std::array<double, 3> centre, right, up;  // world
  double scale = 1, cx = 0, cy = 0;         // pixels per metre, image centre
  std::array<double, 3> forward;            // viewing direction (for depth order)
  std::array<double, 2> project(const std::array<double, 3>& p) const;
};
// joints (F, 22, 3) -> the camera of view v (0 <= v < options.views) in frame f.
RenderCamera render_camera(const Tensor& joints, const RenderOptions& options, int view, int64_t frame);

// joints (F, 22, 3) -> frame f drawn in every view: (views · width) × height.
IndexedImage render_frame(const Tensor& joints, int64_t frame, const RenderOptions& options);
// Every frame of the clip, as render_frame draws it (the clip's cameras computed once).
std::vector<IndexedImage> render_frames(const Tensor& joints, const RenderOptions& options);
// `count` frames evenly spaced over the clip (first and last included), one row each of all
// views, rows stacked top to bottom in `columns` columns: a contact sheet.
IndexedImage render_contact_sheet(const Tensor& joints, int count, int columns, const RenderOptions& options);
// The frames of such a sheet: `count` indices evenly spaced over 0..frames-1, ends included.
std::vector<int64_t> contact_sheet_frames(int64_t frames, int count);
// Images of one size laid out row-major in `columns` columns (fewer when there are fewer cells).
IndexedImage contact_sheet(const std::vector<IndexedImage>& cells, int columns);

// Encoders (in memory) and atomic file writers (nothing is written on error).
std::vector<uint8_t> encode_gif(const std::vector<IndexedImage>& frames, double fps);  // looping
std::vector<uint8_t> encode_png(const IndexedImage& image);                            // 8-bit RGB
void write_gif(const std::filesystem::path& path, const std::vector<IndexedImage>& frames, double fps);
void write_png(const std::filesystem::path& path, const IndexedImage& image);

// The most memory the frames of one render may take (a GIF's frames are held until encoded):
// 1 GiB, e.g. 1,000 frames of 4 views of 512x512. Beyond it render_frames refuses up front.
inline constexpr uint64_t kMaxRenderBytes = uint64_t{1} << 30;

// Renders `joints` (F, 22, 3) to `path`: ".gif" every frame; ".png" frame `png_frame` or, when it
// is negative, a contact sheet of 8 frames in 4 columns. Other extensions are an error.
void render_motion(const Tensor& joints, const std::filesystem::path& path, const RenderOptions& options,
                   int64_t png_frame = -1);

}  // namespace m23::render
