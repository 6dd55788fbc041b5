#include "render/render.h"

#include <gif_lib.h>
#include <png.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <numbers>

#include "geometry/skeleton.h"
#include "render/render_canvas.h"
#include "tensor/error.h"
#include "tensor/io_common.h"

namespace m23::render {
namespace {

using P3 = std::array<double, 3>;
using detail::Canvas;
using detail::chain_color;

P3 sub(const P3& a, const P3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double dot(const P3& a, const P3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
P3 cross(const P3& a, const P3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
P3 normalized(const P3& a) {
  const double n = std::sqrt(dot(a, a));
  return {a[0] / n, a[1] / n, a[2] / n};
}

// The clip as doubles, checked: (F >= 1, 22, 3), finite.
std::vector<P3> clip_points(const Tensor& joints, const char* op) {
  M23_CHECK(joints.defined() && joints.ndim() == 3 && joints.size(0) >= 1 && joints.size(1) == 22 &&
                joints.size(2) == 3,
            "{}: joints must be (F >= 1, 22, 3), got {}", op,
            joints.defined() ? fmt::format("{}", joints.shape()) : "undefined");
  const std::vector<float> v = joints.to_vector();
  std::vector<P3> p(v.size() / 3);
  for (size_t i = 0; i < p.size(); ++i) {
    p[i] = {v[3 * i], v[3 * i + 1], v[3 * i + 2]};
    M23_CHECK(std::isfinite(p[i][0]) && std::isfinite(p[i][1]) && std::isfinite(p[i][2]),
              "{}: joint {} of frame {} is not finite", op, i % 22, i / 22);
  }
  // A body has extent: joints that all sit at one point in every frame (an all-zero array) are
  // not a motion, and would draw an empty picture.
  double extent = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const P3& root = p[i - i % 22];
    for (int a = 0; a < 3; ++a) extent = std::max(extent, std::abs(p[i][a] - root[a]));
  }
  M23_CHECK(extent > 1e-6, "{}: every joint of every frame is at the same point (all zeros?): not a body",
            op);
  return p;
}

void check_options(const RenderOptions& o, const char* op) {
  M23_CHECK(o.width >= 16 && o.height >= 16 && o.width <= 4096 && o.height <= 4096,
            "{}: view size {}x{} must be 16..4096 pixels", op, o.width, o.height);
  M23_CHECK(o.views >= 1 && o.views <= 16, "{}: views {} must be 1..16", op, o.views);
  M23_CHECK(o.line_width >= 1 && o.line_width <= 32, "{}: line width {} must be 1..32", op, o.line_width);
  M23_CHECK(std::isfinite(o.fps) && o.fps > 0, "{}: fps {} must be > 0", op, o.fps);
  M23_CHECK(std::isfinite(o.azimuth_deg) && std::abs(o.azimuth_deg) <= 36000,
            "{}: azimuth {} must be a finite angle (degrees, |a| <= 36000)", op, o.azimuth_deg);
  M23_CHECK(std::isfinite(o.elevation_deg) && std::abs(o.elevation_deg) < 90,
            "{}: elevation {} must be within -90..90 degrees (exclusive)", op, o.elevation_deg);
}

// Refuses to draw `images` images of the options' size when they would take more than
// kMaxRenderBytes (before anything is allocated).
void check_render_size(const RenderOptions& o, int64_t images, const char* op) {
  const uint64_t bytes = static_cast<uint64_t>(images) * static_cast<uint64_t>(o.width) *
                         static_cast<uint64_t>(o.views) * static_cast<uint64_t>(o.height);
  M23_CHECK(
      bytes <= kMaxRenderBytes,
      "{}: {} images of {}x{} pixels ({} views of {}x{}) would take {} MiB, more than the {} MiB a render "
      "may use: render fewer frames or views, or a smaller size",
      op, images, o.width * o.views, o.height, o.views, o.width, o.height, bytes >> 20,
      kMaxRenderBytes >> 20);
}

void draw_view(IndexedImage& img, int x0, const std::vector<P3>& pts, int64_t F, int64_t f,
               const RenderCamera& cam, const RenderOptions& o) {
  Canvas cv(img, x0, 0, o.width, o.height);
  // Ground grid: 0.5 m lines over the clip's floor extent (or the square around the root) and the
  // floor between it and the panel's near edge, plus a margin.
  double xmin = 1e300, xmax = -1e300, zmin = 1e300, zmax = -1e300;
  if (o.follow) {  // a square of the view's size around the root
    const double half = 0.5 * std::max(o.width, o.height) / cam.scale;
    xmin = cam.centre[0] - half, xmax = cam.centre[0] + half, zmin = cam.centre[2] - half,
    zmax = cam.centre[2] + half;
  } else {
    for (const P3& p : pts) {
      xmin = std::min(xmin, p[0]);
      xmax = std::max(xmax, p[0]);
      zmin = std::min(zmin, p[2]);
      zmax = std::max(zmax, p[2]);
    }
  }
  // The floor in front of the clip down to the panel's near edge: where the rays through the two
  // corners of the bottom edge (the top one for a camera looking up) meet y = 0, so the grid lies
  // under the figure however high above the floor it is, and across the whole panel's width.
  if (std::abs(cam.forward[1]) > 1e-3) {
    const double v = cam.forward[1] < 0 ? static_cast<double>(o.height) : 0.0;
    for (const double u : {0.0, static_cast<double>(o.width)}) {
      const double a = (u - cam.cx) / cam.scale, b = (cam.cy - v) / cam.scale;
      const double y = cam.centre[1] + a * cam.right[1] + b * cam.up[1];
      const double s = -y / cam.forward[1];
      const double x = cam.centre[0] + a * cam.right[0] + b * cam.up[0] + s * cam.forward[0];
      const double z = cam.centre[2] + a * cam.right[2] + b * cam.up[2] + s * cam.forward[2];
      xmin = std::min(xmin, x);
      xmax = std::max(xmax, x);
      zmin = std::min(zmin, z);
      zmax = std::max(zmax, z);
    }
  }
  constexpr double kStep = 0.5;
  const double gx0 = std::floor(xmin / kStep - 1) * kStep, gx1 = std::ceil(xmax / kStep + 1) * kStep;
  const double gz0 = std::floor(zmin / kStep - 1) * kStep, gz1 = std::ceil(zmax / kStep + 1) * kStep;
  if (o.grid && (gx1 - gx0) / kStep < 400 && (gz1 - gz0) / kStep < 400) {
    for (double x = gx0; x <= gx1 + 1e-9; x += kStep)
      cv.line(cam.project({x, 0, gz0}), cam.project({x, 0, gz1}), 0, kGrid);
    for (double z = gz0; z <= gz1 + 1e-9; z += kStep)
      cv.line(cam.project({gx0, 0, z}), cam.project({gx1, 0, z}), 0, kGrid);
  }
  if (o.trajectory)
    for (int64_t t = 1; t < F; ++t) {
      const P3& a = pts[static_cast<size_t>((t - 1) * 22)];
      const P3& b = pts[static_cast<size_t>(t * 22)];
      cv.line(cam.project({a[0], 0, a[2]}), cam.project({b[0], 0, b[2]}), 0.5, kTrajectory);
    }
  if (o.figure) {
    // Bones far to near, so that nearer limbs cover farther ones.
    struct Bone {
      double depth;
      int a, b;
      uint8_t color;
    };
    std::vector<Bone> bones;
    const P3* p = pts.data() + f * 22;
    const auto& chains = geometry::smpl22().chains;
    for (size_t c = 0; c < chains.size(); ++c)
      for (size_t k = 0; k + 1 < chains[c].size(); ++k) {
        const int a = chains[c][k], b = chains[c][k + 1];
        const P3 mid = {(p[a][0] + p[b][0]) / 2, (p[a][1] + p[b][1]) / 2, (p[a][2] + p[b][2]) / 2};
        bones.push_back({dot(sub(mid, cam.centre), cam.forward), a, b, chain_color(c)});
      }
    std::sort(bones.begin(), bones.end(), [](const Bone& x, const Bone& y) { return x.depth > y.depth; });
    const double r = 0.5 * o.line_width;
    for (const Bone& bn : bones) {
      cv.line(cam.project(p[bn.a]), cam.project(p[bn.b]), r, bn.color);
      cv.dot(cam.project(p[bn.b])[0], cam.project(p[bn.b])[1], r + 1, kJoint);
    }
    cv.dot(cam.project(p[0])[0], cam.project(p[0])[1], r + 1, kJoint);
  }
  // Progress bar along the bottom.
  const int bar =
      F > 1
          ? static_cast<int>(std::lround(static_cast<double>(f) / static_cast<double>(F - 1) * (o.width - 1)))
          : o.width - 1;
  for (int x = 0; x <= bar; ++x)
    for (int y = o.height - 3; y < o.height; ++y) cv.put(x, y, kBar);
}

class MemorySink {
 public:
  std::vector<uint8_t> bytes;
  static int write(GifFileType* g, const GifByteType* data, int n) {
    auto* self = static_cast<MemorySink*>(g->UserData);
    self->bytes.insert(self->bytes.end(), data, data + n);
    return n;
  }
};

void write_atomic(const std::filesystem::path& path, const char* op, const std::vector<uint8_t>& bytes) {
  io_detail::write_file_atomic(path, op,
                               [&](io_detail::FileSink& s) { s.write(bytes.data(), bytes.size()); });
}

}  // namespace

const std::array<std::array<uint8_t, 3>, 16>& render_palette() {
  static const std::array<std::array<uint8_t, 3>, 16> p = {{{255, 255, 255},
                                                            {205, 205, 210},
                                                            {120, 190, 120},
                                                            {60, 60, 60},
                                                            {40, 90, 220},
                                                            {220, 50, 40},
                                                            {20, 20, 20},
                                                            {150, 150, 160}}};
  return p;
}

std::array<double, 2> RenderCamera::project(const std::array<double, 3>& p) const {
  const P3 d = sub(p, centre);
  return {cx + scale * dot(d, right), cy - scale * dot(d, up)};
}

namespace {

// What every frame's cameras need, computed once per clip (not once per frame: O(F), not O(F²)).
struct Scene {
  std::vector<P3> pts;  // (F, 22)
  int64_t F = 0;
  double ymid = 0;           // half the clip's height, the floor y = 0 included
  P3 box_centre{0, 0, 0};    // centre of the clip's bounding box (fixed camera)
  double radius_follow = 0;  // largest distance of a joint from (root x, ymid, root z) of its frame
  double radius_fixed = 0;   // largest distance of a joint from box_centre
};

Scene make_scene(const Tensor& joints, const char* op) {
  Scene sc;
  sc.pts = clip_points(joints, op);
  sc.F = static_cast<int64_t>(sc.pts.size() / 22);
  double ylo = 0, yhi = 0, xlo = 1e300, xhi = -1e300, zlo = 1e300, zhi = -1e300;
  for (const P3& p : sc.pts) {
    ylo = std::min(ylo, p[1]), yhi = std::max(yhi, p[1]);
    xlo = std::min(xlo, p[0]), xhi = std::max(xhi, p[0]), zlo = std::min(zlo, p[2]),
    zhi = std::max(zhi, p[2]);
  }
  sc.ymid = (ylo + yhi) / 2;
  sc.box_centre = {(xlo + xhi) / 2, sc.ymid, (zlo + zhi) / 2};
  for (int64_t f = 0; f < sc.F; ++f) {
    const P3& r = sc.pts[static_cast<size_t>(f * 22)];
    for (int64_t j = 0; j < 22; ++j) {
      const P3& p = sc.pts[static_cast<size_t>(f * 22 + j)];
      const P3 d = sub(p, {r[0], sc.ymid, r[2]}), e = sub(p, sc.box_centre);
      sc.radius_follow = std::max(sc.radius_follow, std::sqrt(dot(d, d)));
      sc.radius_fixed = std::max(sc.radius_fixed, std::sqrt(dot(e, e)));
    }
  }
  return sc;
}

RenderCamera scene_camera(const Scene& sc, const RenderOptions& o, int view, int64_t frame) {
  RenderCamera cam;
  // Following: around the root's floor position, at half the clip's height.
  const P3& r = sc.pts[static_cast<size_t>(frame * 22)];
  cam.centre = o.follow ? P3{r[0], sc.ymid, r[2]} : sc.box_centre;
  const double az = (o.azimuth_deg + 360.0 * view / o.views) * std::numbers::pi / 180;
  const double el = o.elevation_deg * std::numbers::pi / 180;
  const P3 eye = {std::sin(az) * std::cos(el), std::sin(el), std::cos(az) * std::cos(el)};
  cam.forward = {-eye[0], -eye[1], -eye[2]};
  cam.right = normalized(cross(cam.forward, {0, 1, 0}));
  cam.up = cross(cam.right, cam.forward);
  // Fit into 90% of the view: following, every pose around its own root; fixed, the whole clip.
  const double radius = o.follow ? sc.radius_follow : sc.radius_fixed;
  cam.scale = 0.45 * std::min(o.width, o.height) / std::max(radius, 0.25);
  cam.cx = 0.5 * o.width;
  cam.cy = 0.5 * o.height;
  return cam;
}

IndexedImage scene_frame(const Scene& sc, int64_t frame, const RenderOptions& o) {
  M23_CHECK(frame >= 0 && frame < sc.F, "render_frame: frame {} outside 0..{}", frame, sc.F - 1);
  IndexedImage img = detail::blank_image(o.width * o.views, o.height);
  for (int v = 0; v < o.views; ++v)
    draw_view(img, v * o.width, sc.pts, sc.F, frame, scene_camera(sc, o, v, frame), o);
  return img;
}

}  // namespace

RenderCamera render_camera(const Tensor& joints, const RenderOptions& o, int view, int64_t frame) {
  check_options(o, "render_camera");
  M23_CHECK(view >= 0 && view < o.views, "render_camera: view {} outside 0..{}", view, o.views - 1);
  const Scene sc = make_scene(joints, "render_camera");
  M23_CHECK(frame >= 0 && frame < sc.F, "render_camera: frame {} outside 0..{}", frame, sc.F - 1);
  return scene_camera(sc, o, view, frame);
}

IndexedImage render_frame(const Tensor& joints, int64_t frame, const RenderOptions& o) {
  check_options(o, "render_frame");
  return scene_frame(make_scene(joints, "render_frame"), frame, o);
}

std::vector<IndexedImage> render_frames(const Tensor& joints, const RenderOptions& o) {
  check_options(o, "render_frames");
  const Scene sc = make_scene(joints, "render_frames");
  check_render_size(o, sc.F, "render_frames");
  std::vector<IndexedImage> frames;
  frames.reserve(static_cast<size_t>(sc.F));
  for (int64_t f = 0; f < sc.F; ++f) frames.push_back(scene_frame(sc, f, o));
  return frames;
}

std::vector<int64_t> contact_sheet_frames(int64_t frames, int count) {
  M23_CHECK(frames >= 1 && count >= 1, "contact_sheet_frames: frames {} and count {} must be >= 1", frames,
            count);
  std::vector<int64_t> out;
  for (int i = 0; i < count; ++i)
    out.push_back(count == 1 || frames <= 1
                      ? 0
                      : static_cast<int64_t>(std::lround(static_cast<double>(i) *
                                                         static_cast<double>(frames - 1) / (count - 1))));
  return out;
}

IndexedImage contact_sheet(const std::vector<IndexedImage>& cells, int columns) {
  M23_CHECK(!cells.empty() && columns >= 1, "contact_sheet: {} cells in {} columns (need >= 1 of each)",
            cells.size(), columns);
  const int n = static_cast<int>(cells.size()), cols = std::min(columns, n), rows = (n + cols - 1) / cols;
  const int w = cells[0].width, h = cells[0].height;
  for (const IndexedImage& c : cells)
    M23_CHECK(c.width == w && c.height == h, "contact_sheet: cells must all be {}x{}, got {}x{}", w, h,
              c.width, c.height);
  IndexedImage sheet = detail::blank_image(w * cols, h * rows);
  for (int i = 0; i < n; ++i)
    detail::blit(sheet, cells[static_cast<size_t>(i)], (i % cols) * w, (i / cols) * h);
  return sheet;
}

IndexedImage render_contact_sheet(const Tensor& joints, int count, int columns, const RenderOptions& o) {
  M23_CHECK(count >= 1 && columns >= 1, "render_contact_sheet: count {} and columns {} must be >= 1", count,
            columns);
  check_options(o, "render_contact_sheet");
  const Scene sc = make_scene(joints, "render_contact_sheet");
  std::vector<IndexedImage> cells;
  for (int64_t f : contact_sheet_frames(sc.F, count)) cells.push_back(scene_frame(sc, f, o));
  return contact_sheet(cells, columns);
}

std::vector<uint8_t> encode_gif(const std::vector<IndexedImage>& frames, double fps) {
  M23_CHECK(!frames.empty(), "encode_gif: no frames");
  M23_CHECK(std::isfinite(fps) && fps > 0, "encode_gif: fps {} must be > 0", fps);
  const int W = frames[0].width, H = frames[0].height;
  M23_CHECK(W > 0 && H > 0 && W <= 65535 && H <= 65535, "encode_gif: image size {}x{}", W, H);
  for (const auto& f : frames)
    M23_CHECK(
        f.width == W && f.height == H && f.pixels.size() == static_cast<size_t>(W) * static_cast<size_t>(H),
        "encode_gif: frames must all be {}x{}", W, H);
  MemorySink sink;
  int err = 0;
  GifFileType* g = EGifOpen(&sink, &MemorySink::write, &err);
  M23_CHECK(g != nullptr, "encode_gif: giflib: {}", GifErrorString(err));
  const auto fail = [&](const char* what) {
    const std::string msg = GifErrorString(g->Error) ? GifErrorString(g->Error) : "unknown error";
    int e2 = 0;
    EGifCloseFile(g, &e2);
    throw Error(fmt::format("encode_gif: giflib {}: {}", what, msg));
  };
  EGifSetGifVersion(g, true);
  GifColorType colors[16];
  for (size_t i = 0; i < 16; ++i)
    colors[i] = {render_palette()[i][0], render_palette()[i][1], render_palette()[i][2]};
  ColorMapObject* cmap = GifMakeMapObject(16, colors);
  const int rc = EGifPutScreenDesc(g, W, H, 4, kBackground, cmap);
  GifFreeMapObject(cmap);
  if (rc == GIF_ERROR) fail("screen descriptor");
  // NETSCAPE2.0 application extension: loop forever.
  static GifByteType netscape[] = {'N', 'E', 'T', 'S', 'C', 'A', 'P', 'E', '2', '.', '0'};
  static GifByteType loop[] = {1, 0, 0};
  if (EGifPutExtensionLeader(g, APPLICATION_EXT_FUNC_CODE) == GIF_ERROR ||
      EGifPutExtensionBlock(g, sizeof netscape, netscape) == GIF_ERROR ||
      EGifPutExtensionBlock(g, sizeof loop, loop) == GIF_ERROR || EGifPutExtensionTrailer(g) == GIF_ERROR)
    fail("loop extension");
  const int delay = std::max(1, static_cast<int>(std::lround(100.0 / fps)));  // centiseconds
  std::vector<GifPixelType> row(static_cast<size_t>(W));
  for (const auto& f : frames) {
    GraphicsControlBlock gcb{DISPOSAL_UNSPECIFIED, false, delay, NO_TRANSPARENT_COLOR};
    GifByteType ext[4];
    const size_t n = EGifGCBToExtension(&gcb, ext);
    if (EGifPutExtension(g, GRAPHICS_EXT_FUNC_CODE, static_cast<int>(n), ext) == GIF_ERROR)
      fail("frame delay");
    if (EGifPutImageDesc(g, 0, 0, W, H, false, nullptr) == GIF_ERROR) fail("image descriptor");
    for (int y = 0; y < H; ++y) {
      std::memcpy(row.data(), &f.pixels[static_cast<size_t>(y) * static_cast<size_t>(W)],
                  static_cast<size_t>(W));
      if (EGifPutLine(g, row.data(), W) == GIF_ERROR) fail("pixels");
    }
  }
  if (EGifCloseFile(g, &err) == GIF_ERROR)
    throw Error(fmt::format("encode_gif: giflib close: {}", GifErrorString(err)));
  return std::move(sink.bytes);
}

std::vector<uint8_t> encode_png(const IndexedImage& img) {
  M23_CHECK(img.width > 0 && img.height > 0 &&
                img.pixels.size() == static_cast<size_t>(img.width) * static_cast<size_t>(img.height),
            "encode_png: image {}x{} with {} pixels", img.width, img.height, img.pixels.size());
  std::vector<uint8_t> rgb(img.pixels.size() * 3);
  for (size_t i = 0; i < img.pixels.size(); ++i) {
    M23_CHECK(img.pixels[i] < 16, "encode_png: pixel {} has colour index {} outside the palette", i,
              img.pixels[i]);
    std::memcpy(&rgb[3 * i], render_palette()[img.pixels[i]].data(), 3);
  }
  png_image image;
  std::memset(&image, 0, sizeof image);
  image.version = PNG_IMAGE_VERSION;
  image.width = static_cast<png_uint_32>(img.width);
  image.height = static_cast<png_uint_32>(img.height);
  image.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  M23_CHECK(png_image_write_to_memory(&image, nullptr, &size, 0, rgb.data(), 0, nullptr) != 0,
            "encode_png: libpng: {}", image.message);
  std::vector<uint8_t> out(size);
  M23_CHECK(png_image_write_to_memory(&image, out.data(), &size, 0, rgb.data(), 0, nullptr) != 0,
            "encode_png: libpng: {}", image.message);
  out.resize(size);
  return out;
}

void write_gif(const std::filesystem::path& path, const std::vector<IndexedImage>& frames, double fps) {
  write_atomic(path, "write_gif", encode_gif(frames, fps));
}

void write_png(const std::filesystem::path& path, const IndexedImage& image) {
  write_atomic(path, "write_png", encode_png(image));
}

void render_motion(const Tensor& joints, const std::filesystem::path& path, const RenderOptions& o,
                   int64_t png_frame) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".gif") {
    write_gif(path, render_frames(joints, o), o.fps);
  } else if (ext == ".png") {
    write_png(path,
              png_frame >= 0 ? render_frame(joints, png_frame, o) : render_contact_sheet(joints, 8, 4, o));
  } else {
    throw Error(
        fmt::format("render_motion: {}: unknown image type '{}' (use .gif or .png)", path.string(), ext));
  }
}

}  // namespace m23::render
