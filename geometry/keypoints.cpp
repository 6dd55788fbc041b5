#include "geometry/keypoints.h"

#include <cmath>

#include "geometry/skeleton.h"
#include "geometry/text_lines.h"
#include "tensor/error.h"
#include "tensor/io_common.h"
#include "tensor/io_npy.h"

namespace m23::geometry {
namespace {

const std::vector<std::string> kCoco = {
    "nose",           "left_eye",   "right_eye",   "left_ear",   "right_ear",   "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
    "right_hip",      "left_knee",  "right_knee",  "left_ankle", "right_ankle"};
const std::vector<std::string> kPenn = {
    "head",     "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hip", "right_hip",     "left_knee",      "right_knee", "left_ankle",  "right_ankle"};

// Sources of each SMPL-22 joint (indices into the set's joints; several = their mean).
std::array<std::vector<int>, 22> sources(KeypointSet set) {
  std::array<std::vector<int>, 22> s;
  const auto& names = keypoint_joint_names(set);
  const auto idx = [&](const char* n) {
    for (size_t i = 0; i < names.size(); ++i)
      if (names[i] == n) return static_cast<int>(i);
    throw Error(fmt::format("keypoints: internal: no joint '{}' in {}", n, keypoint_set_name(set)));
  };
  if (set == KeypointSet::Smpl22) {
    for (int j = 0; j < 22; ++j) s[static_cast<size_t>(j)] = {j};
    return s;
  }
  const auto& smpl = smpl22().names;
  for (size_t j = 0; j < 22; ++j)
    for (size_t i = 0; i < names.size(); ++i)
      if (names[i] == smpl[j]) s[j] = {static_cast<int>(i)};
  s[0] = {idx("left_hip"), idx("right_hip")};
  s[12] = {idx("left_shoulder"), idx("right_shoulder")};
  s[15] = set == KeypointSet::Coco17 ? std::vector<int>{idx("left_ear"), idx("right_ear")}
                                     : std::vector<int>{idx("head")};
  return s;
}

}  // namespace

KeypointSet keypoint_set(std::string_view name) {
  if (name == "smpl22") return KeypointSet::Smpl22;
  if (name == "coco17") return KeypointSet::Coco17;
  if (name == "penn13") return KeypointSet::Penn13;
  throw Error(fmt::format("keypoint_set: unknown joint set '{}' (known: smpl22, coco17, penn13)", name));
}

const char* keypoint_set_name(KeypointSet set) {
  switch (set) {
    case KeypointSet::Smpl22:
      return "smpl22";
    case KeypointSet::Coco17:
      return "coco17";
    case KeypointSet::Penn13:
      return "penn13";
  }
  return "?";
}

const std::vector<std::string>& keypoint_joint_names(KeypointSet set) {
  switch (set) {
    case KeypointSet::Coco17:
      return kCoco;
    case KeypointSet::Penn13:
      return kPenn;
    case KeypointSet::Smpl22:
      break;
  }
  return smpl22().names;
}

Smpl22Keypoints to_smpl22(const KeypointClip& clip) {
  const char* set = keypoint_set_name(clip.set);
  const int64_t J = static_cast<int64_t>(keypoint_joint_names(clip.set).size());
  M23_CHECK(clip.xy.defined() && clip.xy.ndim() == 3 && clip.xy.size(1) == J && clip.xy.size(2) == 2,
            "keypoints to_smpl22: xy must be (F, {}, 2) for {}, got {}", J, set,
            clip.xy.defined() ? fmt::format("{}", clip.xy.shape()) : "undefined");
  const int64_t F = clip.xy.size(0);
  M23_CHECK(clip.confidence.defined() && clip.confidence.shape() == Shape({F, J}),
            "keypoints to_smpl22: confidence must be ({}, {}) for {}, got {}", F, J, set,
            clip.confidence.defined() ? fmt::format("{}", clip.confidence.shape()) : "undefined");
  const std::vector<float> xy = clip.xy.to_vector(), conf = clip.confidence.to_vector();
  for (size_t i = 0; i < xy.size(); ++i)
    M23_CHECK(std::isfinite(xy[i]), "keypoints to_smpl22: xy frame {} joint {} is not finite", i / 2 / J,
              i / 2 % J);
  for (size_t i = 0; i < conf.size(); ++i)
    M23_CHECK(conf[i] >= 0 && conf[i] <= 1,
              "keypoints to_smpl22: confidence {} at frame {} joint {} is outside [0, 1]", conf[i], i / J,
              i % J);
  const auto src = sources(clip.set);
  Smpl22Keypoints out;
  out.xy = Tensor::zeros({F, 22, 2});
  out.confidence = Tensor::zeros({F, 22});
  float* oxy = out.xy.data();
  float* oc = out.confidence.data();
  for (size_t j = 0; j < 22; ++j) {
    out.present[j] = !src[j].empty();
    if (src[j].empty()) continue;
    const float n = static_cast<float>(src[j].size());
    for (int64_t f = 0; f < F; ++f) {
      float x = 0, y = 0, c = 1;
      for (int s : src[j]) {
        x += xy[static_cast<size_t>((f * J + s) * 2)];
        y += xy[static_cast<size_t>((f * J + s) * 2 + 1)];
        c = std::min(c, conf[static_cast<size_t>(f * J + s)]);
      }
      const int64_t o = f * 22 + static_cast<int64_t>(j);
      oxy[o * 2] = x / n;
      oxy[o * 2 + 1] = y / n;
      oc[o] = c;
    }
  }
  return out;
}

PennAction::PennAction(const std::filesystem::path& dir) {
  // In this order, so that a missing folder is reported as its keypoints.npy.
  const HostArray kp = read_npy(dir / "keypoints.npy");
  const HostArray vis = read_npy(dir / "visibility.npy");
  *this = PennAction(kp, vis, read_text_file_bounded(dir / "clips.tsv", "PennAction"), dir);
}

PennAction::PennAction(const HostArray& kp, const HostArray& vis, std::string clips_tsv,
                       const std::filesystem::path& dir) {
  M23_CHECK(kp.dtype == DType::F32 && kp.shape.ndim() == 3 && kp.shape[1] == 13 && kp.shape[2] == 2,
            "PennAction: {}: expected float32 (N, 13, 2), got {} {}", (dir / "keypoints.npy").string(),
            dtype_name(kp.dtype), kp.shape);
  rows_ = kp.shape[0];
  M23_CHECK(vis.dtype == DType::U8 && vis.shape == Shape({rows_, 13}),
            "PennAction: {}: expected uint8 ({}, 13), got {} {}", (dir / "visibility.npy").string(), rows_,
            dtype_name(vis.dtype), vis.shape);
  xy_ = kp.to_float();
  visible_ = vis.bytes;
  const detail::TextLines t(std::move(clips_tsv), "PennAction", (dir / "clips.tsv").string());
  const std::vector<std::string_view> header = {"clip_id", "action", "first_frame", "num_frames",
                                                "width",   "height", "train",       "pose_view"};
  for (const detail::TextLine* row : t.table_rows(header)) {
    const detail::TextLine& l = *row;
    PennActionClipInfo c;
    c.clip_id = l.words[0];
    c.action = l.words[1];
    c.first_frame = t.integer(l, 2, "first_frame");
    c.num_frames = t.integer(l, 3, "num_frames");
    c.width = static_cast<int>(t.integer(l, 4, "width"));
    c.height = static_cast<int>(t.integer(l, 5, "height"));
    const int64_t train = t.integer(l, 6, "train");
    c.pose_view = l.words[7];
    if (train != 0 && train != 1) t.fail(l.number, "train must be 0 or 1");
    c.train = train == 1;
    if (c.first_frame < 0 || c.num_frames < 1 || c.first_frame + c.num_frames > rows_)
      t.fail(l.number, fmt::format("frames {}..{} outside the {} keypoint rows", c.first_frame,
                                   c.first_frame + c.num_frames - 1, rows_));
    clips_.push_back(std::move(c));
  }
}

size_t PennAction::find(std::string_view clip_id) const {
  for (size_t i = 0; i < clips_.size(); ++i)
    if (clips_[i].clip_id == clip_id) return i;
  throw Error(fmt::format("PennAction: no clip '{}'", clip_id));
}

KeypointClip PennAction::clip(size_t i, bool anatomical_sides) const {
  M23_CHECK(i < clips_.size(), "PennAction: clip index {} outside the {} clips", i, clips_.size());
  const PennActionClipInfo& c = clips_[i];
  KeypointClip k;
  k.set = KeypointSet::Penn13;
  k.fps = 30;
  k.xy = Tensor::empty({c.num_frames, 13, 2});
  k.confidence = Tensor::empty({c.num_frames, 13});
  float* xy = k.xy.data();
  float* conf = k.confidence.data();
  for (int64_t f = 0; f < c.num_frames; ++f)
    for (int j = 0; j < 13; ++j) {
      // Pairs (1,2), (3,4), ... (11,12) swap: odd j <-> j+1.
      const int s = !anatomical_sides || j == 0 ? j : (j % 2 == 1 ? j + 1 : j - 1);
      const int64_t row = c.first_frame + f;
      xy[(f * 13 + j) * 2] = xy_[static_cast<size_t>((row * 13 + s) * 2)];
      xy[(f * 13 + j) * 2 + 1] = xy_[static_cast<size_t>((row * 13 + s) * 2 + 1)];
      conf[f * 13 + j] = visible_[static_cast<size_t>(row * 13 + s)] ? 1.0f : 0.0f;
    }
  return k;
}

}  // namespace m23::geometry
