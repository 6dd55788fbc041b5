#include "data/mirror.h"

#include <cstring>

#include "data/layout_detail.h"
#include "tensor/error.h"

// Switch for m23::text (text/tokenize.h): 1 once text/ is built into m23_text. Until then captions
// are written without tokens and mirrored captions keep their words (the tests say so).
#define M23_DATASETS_HAVE_TEXT 1
#if M23_DATASETS_HAVE_TEXT
#include "text/tokenize.h"
#endif

namespace m23::data {
using geometry::Positions;
using geometry::Vec3;

namespace detail {
std::string caption_pos_tokens(std::string_view caption) {
#if M23_DATASETS_HAVE_TEXT
  return text::pos_tokens(caption);
#else
  (void)caption;
  return {};
#endif
}
std::string caption_mirror(std::string_view caption) {
#if M23_DATASETS_HAVE_TEXT
  return text::mirror_left_right(caption);
#else
  return std::string(caption);
#endif
}
}  // namespace detail

const std::array<int, 22>& smpl22_mirror_index() {
  static const std::array<int, 22> idx = [] {
    std::array<int, 22> a{};
    for (int j = 0; j < 22; ++j) a[static_cast<size_t>(j)] = j;
    for (auto [l, r] : kSmpl22MirrorPairs) {
      a[static_cast<size_t>(l)] = r;
      a[static_cast<size_t>(r)] = l;
    }
    return a;
  }();
  return idx;
}

void mirror_rows(float* data, int64_t frames, int channels, bool negate_x) {
  const auto& idx = smpl22_mirror_index();
  const size_t C = static_cast<size_t>(channels);
  float tmp[22 * 8];
  M23_CHECK(channels >= 1 && channels <= 8, "mirror_rows: {} channels per joint (1..8)", channels);
  for (int64_t f = 0; f < frames; ++f) {
    float* row = data + f * 22 * channels;
    std::memcpy(tmp, row, 22 * C * sizeof(float));
    for (size_t j = 0; j < 22; ++j) {
      std::memcpy(row + j * C, tmp + static_cast<size_t>(idx[j]) * C, C * sizeof(float));
      if (negate_x) row[j * C] = -row[j * C];
    }
  }
}

Tensor mirror_points(const Tensor& points) {
  M23_CHECK(points.ndim() >= 2 && points.size(-2) == 22 && points.size(-1) >= 1 && points.size(-1) <= 8,
            "mirror_points: expected (..., 22, C), got {}", points.shape());
  Tensor out = points.clone();
  const int C = static_cast<int>(points.size(-1));
  mirror_rows(out.data(), out.numel() / (22 * C), C, true);
  return out;
}

Tensor mirror_joint_values(const Tensor& values) {
  M23_CHECK(values.ndim() >= 1 && values.size(-1) == 22, "mirror_joint_values: expected (..., 22), got {}",
            values.shape());
  Tensor out = values.clone();
  mirror_rows(out.data(), out.numel() / 22, 1, false);
  return out;
}

std::string mirror_caption(std::string_view caption) { return detail::caption_mirror(caption); }

Clip3D mirror_clip(const Clip3D& clip) {
  Clip3D m;
  m.name = "M" + clip.name;
  m.fps = clip.fps;
  m.joints = Positions(clip.joints.frames, clip.joints.joints, Vec3::Zero());
  M23_CHECK(clip.joints.joints == 22, "mirror_clip: '{}' has {} joints, not 22", clip.name,
            clip.joints.joints);
  const auto& idx = smpl22_mirror_index();
  for (int64_t f = 0; f < clip.joints.frames; ++f)
    for (int j = 0; j < 22; ++j) {
      Vec3 p = clip.joints(f, idx[static_cast<size_t>(j)]);
      p.x() = -p.x();
      m.joints(f, j) = p;
    }
  for (const Caption& c : clip.captions)
    m.captions.push_back({mirror_caption(c.text), mirror_caption(c.tokens), c.start, c.end});
  return m;
}

}  // namespace m23::data
