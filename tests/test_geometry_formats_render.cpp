// Rendering: GIF files decoded by giflib (header, size, frame count, loop, pixels equal to the
// rendered frames), PNG files decoded by libpng (signature, IHDR size, pixels through the
// palette), the figure's pixels lie where its joints project and move with it, views side by side;
// the preview of a sample (the 3D panel beside its 2D views): upright figures in the chains'
// colours, fitted scales, the layout for any V, the GIF's frames.
#include <doctest/doctest.h>
#include <gif_lib.h>
#include <png.h>

#include <cstring>
#include <numbers>

#include "geometry/local_motion.h"
#include "geometry/skeleton.h"
#include "render/render.h"
#include "render/render_views.h"
#include "tensor/ops.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;
using namespace m23::render;

namespace {

// The HumanML3D rest pose (feet at y = 0), walking 2 cm per frame along +z, F frames.
Tensor walking(int64_t F) {
  const auto& sk = smpl22();
  const auto& off = humanml3d_reference_offsets();
  std::vector<Vec3> p(22);
  for (size_t j = 0; j < 22; ++j)
    p[j] = sk.parents[j] < 0 ? Vec3(0, 0.95, 0) : Vec3(p[static_cast<size_t>(sk.parents[j])] + off[j]);
  double low = 1e9;
  for (const Vec3& v : p) low = std::min(low, v.y());
  Tensor t = Tensor::empty({F, 22, 3});
  for (int64_t f = 0; f < F; ++f)
    for (int64_t j = 0; j < 22; ++j) {
      t.set({f, j, 0}, static_cast<float>(p[static_cast<size_t>(j)].x()));
      t.set({f, j, 1}, static_cast<float>(p[static_cast<size_t>(j)].y() - low));
      t.set({f, j, 2}, static_cast<float>(p[static_cast<size_t>(j)].z() + 0.02 * static_cast<double>(f)));
    }
  return t;
}

struct GifReader {
  const std::vector<uint8_t>& bytes;
  size_t pos = 0;
  static int read(GifFileType* g, GifByteType* out, int n) {
    auto* self = static_cast<GifReader*>(g->UserData);
    const size_t k = std::min(static_cast<size_t>(n), self->bytes.size() - self->pos);
    std::memcpy(out, self->bytes.data() + self->pos, k);
    self->pos += k;
    return static_cast<int>(k);
  }
};

}  // namespace

TEST_CASE("render: the figure's pixels are where its joints project, and move with it") {
  const Tensor clip = walking(30);
  RenderOptions o;
  const IndexedImage a = render_frame(clip, 0, o);
  RenderOptions empty = o;
  empty.figure = false;
  const IndexedImage bg = render_frame(clip, 0, empty);
  REQUIRE(a.width == 320);
  REQUIRE(a.height == 320);
  // Pixels that differ from the figure-less picture: in the box of the projected joints.
  const RenderCamera cam = render_camera(clip, o, 0, 0);
  double x0 = 1e9, x1 = -1e9, y0 = 1e9, y1 = -1e9;
  for (int64_t j = 0; j < 22; ++j) {
    const auto q = cam.project(point(clip, 0, j));
    x0 = std::min(x0, q[0]), x1 = std::max(x1, q[0]), y0 = std::min(y0, q[1]), y1 = std::max(y1, q[1]);
  }
  int changed = 0, outside = 0, left = 0, right = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x)
      if (a.at(x, y) != bg.at(x, y)) {
        ++changed;
        outside += x < x0 - 4 || x > x1 + 4 || y < y0 - 4 || y > y1 + 4;
        left += a.at(x, y) == kLeft;
        right += a.at(x, y) == kRight;
      }
  CHECK(changed > 300);
  CHECK(outside == 0);
  CHECK(left > 50);
  CHECK(right > 50);
  // Seen from the front (+z), the figure's left (+x) is on the image right: blue right of red.
  double lx = 0, rx = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) {
      lx += a.at(x, y) == kLeft ? x : 0;
      rx += a.at(x, y) == kRight ? x : 0;
    }
  CHECK(lx / left > rx / right);
  // A following camera keeps a translating figure in place (orthographic), while the floor grid
  // moves under it; a fixed camera sees the figure move (58 cm along +z and up the image).
  const IndexedImage b = render_frame(clip, 29, o);
  int same_figure = 0, figure = 0, grid_moved = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i) {
    const bool fa = a.pixels[i] == kLeft || a.pixels[i] == kRight,
               fb = b.pixels[i] == kLeft || b.pixels[i] == kRight;
    figure += fa;
    same_figure += fa && fb;
    grid_moved += (a.pixels[i] == kGrid) != (b.pixels[i] == kGrid);
  }
  CHECK(same_figure > 0.97 * figure);
  CHECK(grid_moved > 100);
  RenderOptions fixed = o;
  fixed.follow = false;
  const IndexedImage fa = render_frame(clip, 0, fixed), fb = render_frame(clip, 29, fixed);
  int moved = 0;
  for (size_t i = 0; i < fa.pixels.size(); ++i) moved += (fa.pixels[i] == kLeft) != (fb.pixels[i] == kLeft);
  CHECK(moved > 50);

  CHECK_ERROR(render_frame(Tensor::zeros({3, 21, 3}), 0, o), "render_frame", "(F >= 1, 22, 3)");
  CHECK_ERROR(render_frame(clip, 30, o), "render_frame", "frame 30 outside 0..29");
  Tensor bad = clip.clone();
  bad.set({2, 5, 1}, NAN);
  CHECK_ERROR(render_frame(bad, 0, o), "render_frame", "joint 5 of frame 2 is not finite");
  RenderOptions big = o;
  big.views = 0;
  CHECK_ERROR(render_frame(clip, 0, big), "render_frame", "views 0 must be 1..16");
  // Angles that are not angles, and a body that is not one.
  RenderOptions odd = o;
  odd.elevation_deg = NAN;
  CHECK_ERROR(render_frame(clip, 0, odd), "render_frame", "elevation nan must be within -90..90");
  odd = o;
  odd.azimuth_deg = INFINITY;
  CHECK_ERROR(render_frame(clip, 0, odd), "render_frame", "azimuth inf must be a finite angle");
  CHECK_ERROR(render_frame(Tensor::zeros({3, 22, 3}), 0, o), "render_frame",
              "every joint of every frame is at the same point");
  // What the frames of a render would take is bounded before anything is drawn: 20 frames of
  // 16 views of 4096x4096 are 5 GiB.
  big = o;
  big.views = 16;
  big.width = big.height = 4096;
  CHECK_ERROR(
      render_frames(clip.slice(0, 0, 20), big), "render_frames",
      "20 images of 65536x4096 pixels (16 views of 4096x4096) would take 5120 MiB, more than the 1024 MiB");
}

TEST_CASE("render: the floor grid reaches every edge of the panel, under a figure high above it too") {
  // A figure 1.6 m above the floor (what a bad recovery makes), followed or fixed, from 15° and
  // 40° up: grid lines reach the left and right edges of the panel's bottom rows, so the floor is
  // visible under the figure wherever it is (a fixed camera used to draw it over the clip's own
  // footprint only: a small patch in the middle).
  Tensor high = walking(30);
  for (int64_t f = 0; f < 30; ++f)
    for (int64_t j = 0; j < 22; ++j) high.set({f, j, 1}, high.at({f, j, 1}) + 1.6f);
  for (const bool follow : {true, false})
    for (const double elevation : {15.0, 40.0}) {
      RenderOptions o;
      o.follow = follow;
      o.elevation_deg = elevation;
      const IndexedImage img = render_frame(high, 15, o);
      for (int q = 0; q < 8; q += 7) {  // the bottom eighth of the rows, at the left and right edges
        int grid = 0;
        for (int y = img.height * 7 / 8; y < img.height - 3; ++y)  // above the progress bar
          for (int x = q * img.width / 8; x < (q + 1) * img.width / 8; ++x) grid += img.at(x, y) == kGrid;
        INFO("follow " << follow << ", elevation " << elevation << ", eighth " << q);
        CHECK(grid > 20);
      }
    }
}

TEST_CASE("render: GIF files decode with giflib (size, frame count, pixels)") {
  const Tensor clip = walking(12);
  RenderOptions o;
  o.width = 96;
  o.height = 80;
  o.views = 3;
  TempDir dir;
  render_motion(clip, dir / "w.gif", o);
  std::ifstream f(dir / "w.gif", std::ios::binary);
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  REQUIRE(bytes.size() > 13);
  CHECK(std::memcmp(bytes.data(), "GIF89a", 6) == 0);
  CHECK(bytes[6] + 256 * bytes[7] == 288);  // 3 views of 96
  CHECK(bytes[8] + 256 * bytes[9] == 80);
  GifReader r{bytes};
  int err = 0;
  GifFileType* g = DGifOpen(&r, &GifReader::read, &err);
  REQUIRE(g != nullptr);
  REQUIRE(DGifSlurp(g) == GIF_OK);
  CHECK(g->ImageCount == 12);
  CHECK(g->SWidth == 288);
  GraphicsControlBlock gcb;
  REQUIRE(DGifSavedExtensionToGCB(g, 3, &gcb) == GIF_OK);
  CHECK(gcb.DelayTime == 5);  // 20 fps
  for (int k : {0, 7, 11}) {
    const IndexedImage want = render_frame(clip, k, o);
    const SavedImage& s = g->SavedImages[k];
    REQUIRE(s.ImageDesc.Width == 288);
    CHECK(std::memcmp(s.RasterBits, want.pixels.data(), want.pixels.size()) == 0);
  }
  DGifCloseFile(g, &err);
  CHECK_ERROR(render_motion(clip, dir / "w.jpg", o), "w.jpg", "unknown image type '.jpg'");
  CHECK_ERROR(encode_gif({}, 20), "encode_gif", "no frames");
  CHECK(!std::filesystem::exists(dir / "w.jpg"));
}

TEST_CASE("render: PNG frames and contact sheets decode with libpng") {
  const Tensor clip = walking(40);
  RenderOptions o;
  o.width = 64;
  o.height = 48;
  o.views = 2;
  TempDir dir;
  for (int64_t frame : {int64_t{5}, int64_t{-1}}) {
    render_motion(clip, dir / "x.png", o, frame);
    std::ifstream f(dir / "x.png", std::ios::binary);
    const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    REQUIRE(bytes.size() > 33);
    CHECK(std::memcmp(bytes.data(), "\x89PNG\r\n\x1a\n", 8) == 0);
    CHECK(std::memcmp(bytes.data() + 12, "IHDR", 4) == 0);
    const auto be32 = [&](size_t at) {
      return (uint32_t{bytes[at]} << 24) | (uint32_t{bytes[at + 1]} << 16) | (uint32_t{bytes[at + 2]} << 8) |
             bytes[at + 3];
    };
    const IndexedImage want = frame >= 0 ? render_frame(clip, frame, o) : render_contact_sheet(clip, 8, 4, o);
    CHECK(want.width == (frame >= 0 ? 128 : 512));
    CHECK(want.height == (frame >= 0 ? 48 : 96));
    CHECK(be32(16) == static_cast<uint32_t>(want.width));
    CHECK(be32(20) == static_cast<uint32_t>(want.height));
    png_image img;
    std::memset(&img, 0, sizeof img);
    img.version = PNG_IMAGE_VERSION;
    REQUIRE(png_image_begin_read_from_memory(&img, bytes.data(), bytes.size()) != 0);
    img.format = PNG_FORMAT_RGB;
    std::vector<uint8_t> rgb(PNG_IMAGE_SIZE(img));
    REQUIRE(png_image_finish_read(&img, nullptr, rgb.data(), 0, nullptr) != 0);
    size_t mismatches = 0;
    for (size_t i = 0; i < want.pixels.size(); ++i)
      mismatches += std::memcmp(&rgb[3 * i], render_palette()[want.pixels[i]].data(), 3) != 0;
    CHECK(mismatches == 0);
  }
  // A contact sheet's cells are the frames: cell 0 is frame 0, the last cell frame 39.
  const IndexedImage sheet = render_contact_sheet(clip, 8, 4, o);
  const IndexedImage last = render_frame(clip, 39, o);
  for (int y = 0; y < last.height; ++y)
    CHECK(std::memcmp(&sheet.pixels[static_cast<size_t>(48 + y) * 512 + 384],
                      &last.pixels[static_cast<size_t>(y) * 128], 128) == 0);
}

// ---- The preview: the 3D panel beside the 2D views (geometry/render_views.h) ----

namespace {

// The walking clip seen by 4 cameras at 90-degree steps (view 0 from azimuth 0), as the model's
// views: (4, F, 22, 2) box-normalised local motion.
Tensor walking_views(const Tensor& clip) {
  std::vector<Camera> cams;
  for (int v = 0; v < 4; ++v) cams.emplace_back(v * std::numbers::pi / 2, 5 * std::numbers::pi / 180, 4.5);
  return local_motion_2d(clip, cams, Projection::Orthographic, 0).x;
}

bool drawn(uint8_t c) { return c != kBackground; }

struct DecodedGif {
  int width = 0, height = 0, frames = 0;
  std::vector<std::vector<uint8_t>> rasters;
};

DecodedGif decode_gif(const std::filesystem::path& path) {
  int err = 0;
  GifFileType* g = DGifOpenFileName(path.c_str(), &err);
  REQUIRE(g != nullptr);
  REQUIRE(DGifSlurp(g) == GIF_OK);
  DecodedGif d{g->SWidth, g->SHeight, g->ImageCount, {}};
  for (int k = 0; k < g->ImageCount; ++k) {
    const SavedImage& s = g->SavedImages[k];
    REQUIRE(s.ImageDesc.Width == d.width);
    REQUIRE(s.ImageDesc.Height == d.height);
    d.rasters.emplace_back(s.RasterBits, s.RasterBits + static_cast<size_t>(d.width) * d.height);
  }
  DGifCloseFile(g, &err);
  return d;
}

}  // namespace

TEST_CASE("render views: upright people, left limbs in the left colour, one scale that fits the panel") {
  const Tensor clip = walking(12);
  const Tensor views = walking_views(clip);
  REQUIRE(views.shape() == Shape{4, 12, 22, 2});
  // The views' image y is down (OpenCV cameras): the head (joint 15, point 14) above the feet
  // (joints 10, 11: points 9, 10) means a smaller y.
  CHECK(views.at({0, 0, 14, 1}) < 0);
  CHECK(views.at({0, 0, 9, 1}) > 0);
  ViewPanelOptions o;
  o.frame = false;
  o.label = false;
  o.next_root_frames = 0;
  const std::vector<double> scales = view_panel_scales(views, o);
  REQUIRE(scales.size() == 4);
  for (int v = 0; v < 4; ++v) {
    INFO("view ", v);
    const IndexedImage p = render_view_panel(views, v, 5, o);
    REQUIRE(p.width == 160);
    REQUIRE(p.height == 160);
    const double s = scales[static_cast<size_t>(v)];
    const auto head = view_panel_pixel(views.at({v, 5, 14, 0}), views.at({v, 5, 14, 1}), s, o);
    const auto foot = view_panel_pixel(views.at({v, 5, 9, 0}), views.at({v, 5, 9, 1}), s, o);
    CHECK(head[1] < 80);
    CHECK(foot[1] > 80);
    // The topmost drawn row is the head's, the lowest the feet's; the spine rises from the root
    // at the centre; nothing touches the panel's edge, and the figure spans most of its height.
    int top = 1000, bottom = -1, spine = 0, edge = 0;
    double spine_y = 0;
    for (int y = 0; y < p.height; ++y)
      for (int x = 0; x < p.width; ++x)
        if (drawn(p.at(x, y))) {
          top = std::min(top, y), bottom = std::max(bottom, y);
          edge += x == 0 || y == 0 || x == p.width - 1 || y == p.height - 1;
          if (p.at(x, y) == kSpine) ++spine, spine_y += y;
        }
    CHECK(std::abs(top - head[1]) <= 3);
    CHECK(bottom >= foot[1] - 1);
    CHECK(spine > 30);
    CHECK(spine_y / spine < 80);
    CHECK(edge == 0);
    CHECK(bottom - top > 120);
    // The root is at the centre.
    CHECK(p.at(80, 80) == kJoint);
    if (v % 2 == 0) {  // front and back: the shins apart, each in its side's colour
      const auto mid = [&](int64_t a, int64_t b) {  // a, b: local points
        const auto pa = view_panel_pixel(views.at({v, 5, a, 0}), views.at({v, 5, a, 1}), s, o);
        const auto pb = view_panel_pixel(views.at({v, 5, b, 0}), views.at({v, 5, b, 1}), s, o);
        return p.at(static_cast<int>(std::lround((pa[0] + pb[0]) / 2)),
                    static_cast<int>(std::lround((pa[1] + pb[1]) / 2)));
      };
      CHECK(mid(3, 6) == kLeft);    // left knee (4) - left ankle (7)
      CHECK(mid(4, 7) == kRight);   // right knee (5) - right ankle (8)
      CHECK(mid(8, 11) == kSpine);  // spine3 (9) - neck (12)
    }
  }
  // Across all frames nothing reaches the edge, and the largest extent nearly does: the scale is
  // fitted over every frame. The scale follows the data: 4x larger views draw the same pictures.
  const Tensor big = views * 4.0f;
  for (int v = 0; v < 4; ++v) {
    int lo = 1000, hi = -1;
    for (int64_t f = 0; f < 12; ++f) {
      const IndexedImage p = render_view_panel(views, v, f, o);
      CHECK(render_view_panel(big, v, f, o).pixels == p.pixels);
      for (int y = 0; y < p.height; ++y)
        for (int x = 0; x < p.width; ++x)
          if (drawn(p.at(x, y))) lo = std::min({lo, x, y}), hi = std::max({hi, x, y});
    }
    CHECK(lo >= 1);
    CHECK(hi <= 158);
    CHECK(std::min(lo, 159 - hi) <= 4);
  }
  CHECK(view_panel_scales(big, o)[1] == doctest::Approx(scales[1] / 4));
  // The next-root line (trajectory colour) starts at the root; the frame and label are drawn. The
  // clip walks along +z: seen from the side (view 1), not from the front (view 0).
  ViewPanelOptions full;
  const IndexedImage q = render_view_panel(views, 1, 5, full);
  int traj = 0, grid_edge = 0, label = 0;
  for (int y = 0; y < q.height; ++y)
    for (int x = 0; x < q.width; ++x) {
      traj += q.at(x, y) == kTrajectory;
      grid_edge += (x == 0 || y == 0 || x == 159 || y == 159) && q.at(x, y) == kGrid;
      label += x < 20 && y < 16 && q.at(x, y) == kSpine;
    }
  CHECK(traj > 10);
  int front_traj = 0;
  for (uint8_t c : render_view_panel(views, 0, 5, full).pixels) front_traj += c == kTrajectory;
  CHECK(front_traj < traj / 2);
  CHECK(grid_edge == 4 * 159);
  CHECK(label > 20);
}

TEST_CASE("render views: the preview layout for V = 2, 3, 4, 5, 10 and its frames") {
  const PreviewOptions o;
  struct Want {
    int v, width, height, columns, rows;
  };
  for (const Want& w : {Want{2, 640, 320, 2, 1}, Want{3, 640, 320, 2, 2}, Want{4, 640, 320, 2, 2},
                        Want{5, 800, 320, 3, 2}, Want{10, 960, 480, 4, 3}, Want{1, 480, 320, 1, 1}}) {
    INFO("V = ", w.v);
    const PreviewLayout L = preview_layout(w.v, o);
    CHECK(L.width == w.width);
    CHECK(L.height == w.height);
    CHECK(L.columns == w.columns);
    CHECK(L.rows == w.rows);
    CHECK(L.scene_width == 320);
    REQUIRE(L.panels.size() == static_cast<size_t>(w.v));
    CHECK(L.panels[0] == std::array<int, 2>{320, 0});
    const auto& last = L.panels.back();
    CHECK(last[0] == 320 + ((w.v - 1) % w.columns) * 160);
    CHECK(last[1] == ((w.v - 1) / w.columns) * 160);
  }
  // A frame of the preview: the 3D panel (its "3D" label aside) and each view's panel in place.
  const Tensor clip = walking(12);
  const Tensor views4 = walking_views(clip);
  for (int64_t V : {int64_t{3}, int64_t{4}}) {
    const Tensor views = views4.slice(0, 0, V).contiguous();
    const IndexedImage img = render_preview_frame(clip, views, 7, o);
    const PreviewLayout L = preview_layout(static_cast<int>(V), o);
    REQUIRE(img.width == L.width);
    REQUIRE(img.height == L.height);
    const IndexedImage scene = render_frame(clip, 7, o.scene);
    int scene_diff = 0;
    for (int y = 0; y < 320; ++y)
      for (int x = 0; x < 320; ++x) scene_diff += img.at(x, y) != scene.at(x, y) && !(x < 20 && y < 16);
    CHECK(scene_diff == 0);
    for (int v = 0; v < V; ++v) {
      const IndexedImage p = render_view_panel(views, v, 7, o.panel);
      int diff = 0;
      for (int y = 0; y < 160; ++y)
        for (int x = 0; x < 160; ++x) diff += img.at(L.panels[v][0] + x, L.panels[v][1] + y) != p.at(x, y);
      CHECK(diff == 0);
    }
    if (V == 3)  // the empty fourth cell
      for (int y = 160; y < 320; ++y)
        for (int x = 480; x < 640; ++x) REQUIRE(img.at(x, y) == kBackground);
  }
}

TEST_CASE("render views: the preview GIF and PNG decode (size, frame count, pixels); bad input") {
  const Tensor clip = walking(12);
  const Tensor views = walking_views(clip);
  PreviewOptions o;
  o.scene.fps = 30;
  TempDir dir;
  render_preview(clip, views, dir / "p.gif", o);
  const DecodedGif g = decode_gif(dir / "p.gif");
  CHECK(g.width == 640);
  CHECK(g.height == 320);
  CHECK(g.frames == 12);
  for (int k : {0, 11})
    CHECK(g.rasters[static_cast<size_t>(k)] == render_preview_frame(clip, views, k, o).pixels);
  // The PNG contact sheet: 6 frames in 2 columns.
  render_preview(clip, views, dir / "p.png", o);
  std::ifstream f(dir / "p.png", std::ios::binary);
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  REQUIRE(bytes.size() > 24);
  CHECK(std::memcmp(bytes.data() + 12, "IHDR", 4) == 0);
  CHECK(bytes[16] * 16777216 + bytes[17] * 65536 + bytes[18] * 256 + bytes[19] == 1280);
  CHECK(bytes[20] * 16777216 + bytes[21] * 65536 + bytes[22] * 256 + bytes[23] == 960);
  CHECK(contact_sheet_frames(12, 6) == std::vector<int64_t>{0, 2, 4, 7, 9, 11});

  CHECK_ERROR(render_preview(clip, views.slice(2, 0, 21).contiguous(), dir / "x.gif", o),
              "render_preview_frames", "views must be (1 <= V <= 16, F >= 1, 22, 2), got (4, 12, 21, 2)");
  CHECK_ERROR(render_view_panel(Tensor::zeros({12, 22, 2}), 0, 0, {}), "render_view_panel", "views must be");
  CHECK_ERROR(render_preview_frame(clip, views.slice(1, 0, 11).contiguous(), 0, o), "render_preview_frame",
              "the views have 11 frames, the joints 12");
  Tensor bad = views.clone();
  bad.set({1, 2, 5, 1}, NAN);
  CHECK_ERROR(render_preview(clip, bad, dir / "x.gif", o), "render_preview_frames",
              "point 5 of frame 2 of view 1 is not finite");
  Tensor bad_joints = clip.clone();
  bad_joints.set({3, 4, 0}, INFINITY);
  CHECK_ERROR(render_preview(bad_joints, views, dir / "x.gif", o), "render_frames",
              "joint 4 of frame 3 is not finite");
  CHECK_ERROR(render_view_panel(views, 4, 0, {}), "render_view_panel", "view 4 outside 0..3");
  CHECK_ERROR(render_preview_frame(clip, views, 12, o), "render_preview_frame", "frame 12 outside 0..11");
  CHECK_ERROR(render_preview(clip, views, dir / "x.bmp", o), "x.bmp", "unknown image type '.bmp'");
  CHECK_ERROR(preview_layout(17, o), "preview_layout", "views 17 must be 1..16");
  PreviewOptions tiny = o;
  tiny.panel.size = 8;
  CHECK_ERROR(render_preview(clip, views, dir / "x.gif", tiny), "render_preview_frames",
              "view panel size 8 must be 32..4096");
  CHECK(!std::filesystem::exists(dir / "x.gif"));
  CHECK(!std::filesystem::exists(dir / "x.bmp"));
}
