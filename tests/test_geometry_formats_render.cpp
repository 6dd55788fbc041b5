// Rendering: GIF files decoded by giflib (header, size, frame count, loop, pixels equal to the
// rendered frames), PNG files decoded by libpng (signature, IHDR size, pixels through the
// palette), the figure's pixels lie where its joints project and move with it, views side by side.
#include <doctest/doctest.h>
#include <gif_lib.h>
#include <png.h>

#include <cstring>

#include "geometry/render.h"
#include "geometry/skeleton.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;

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
