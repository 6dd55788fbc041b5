#include "data/import_penn.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include "tensor/error.h"

namespace m23::data {
using geometry::KeypointClip;
using geometry::PennAction;
using geometry::PennActionClipInfo;

namespace fs = std::filesystem;

namespace {

const std::map<std::string, std::vector<std::string>, std::less<>>& action_phrases() {
  static const std::map<std::string, std::vector<std::string>, std::less<>> t = {
      {"baseball_pitch",
       {"a person pitches a baseball.", "someone winds up and throws a baseball pitch.",
        "the person throws a pitch overhand."}},
      {"baseball_swing",
       {"a person swings a baseball bat.", "someone takes a swing with a baseball bat.",
        "the person swings a bat at a pitch."}},
      {"bench_press",
       {"a person lies on a bench and presses a barbell up.", "someone does a bench press.",
        "the person pushes a barbell up from the chest while lying on a bench."}},
      {"bowl",
       {"a person bowls a bowling ball.", "someone steps forward and rolls a bowling ball.",
        "the person swings the arm and releases a bowling ball down the lane."}},
      {"clean_and_jerk",
       {"a person lifts a barbell in a clean and jerk.",
        "someone lifts a barbell to the shoulders and then jerks it overhead.",
        "the person does a clean and jerk with a heavy barbell."}},
      {"golf_swing",
       {"a person swings a golf club.", "someone takes a golf swing.",
        "the person hits a golf ball with a full swing."}},
      {"jump_rope",
       {"a person jumps rope.", "someone skips with a jump rope.",
        "the person hops repeatedly over a swinging rope."}},
      {"jumping_jacks",
       {"a person does jumping jacks.", "someone jumps while spreading the arms and legs, again and again.",
        "the person performs jumping jacks."}},
      {"pullup",
       {"a person does pull-ups on a bar.", "someone pulls the body up to a bar and lowers it again.",
        "the person hangs from a bar and does pull-ups."}},
      {"pushup",
       {"a person does push-ups.", "someone lowers the chest to the floor and pushes back up.",
        "the person performs push-ups on the ground."}},
      {"situp",
       {"a person does sit-ups.", "someone lies on the back and curls the upper body up, repeatedly.",
        "the person performs sit-ups on the floor."}},
      {"squat",
       {"a person does squats.", "someone bends the knees into a squat and stands back up.",
        "the person squats down and rises, repeatedly."}},
      {"strum_guitar",
       {"a person strums a guitar.", "someone plays the guitar.",
        "the person strums the strings of a guitar."}},
      {"tennis_forehand",
       {"a person hits a tennis forehand.", "someone swings a tennis racket in a forehand stroke.",
        "the person plays a forehand shot in tennis."}},
      {"tennis_serve",
       {"a person serves a tennis ball.", "someone tosses a tennis ball up and serves.",
        "the person hits a tennis serve overhead."}},
  };
  return t;
}

}  // namespace

const std::vector<std::string>& penn_repetition_actions() {
  static const std::vector<std::string> v = {"bench_press", "jumping_jacks", "pullup",
                                             "pushup",      "situp",         "squat"};
  return v;
}

double penn_return_ratio(const KeypointClip& clip) {
  const Tensor xy = clip.xy.contiguous();
  M23_CHECK(
      clip.set == geometry::KeypointSet::Penn13 && xy.ndim() == 3 && xy.size(1) == 13 && xy.size(0) >= 2,
      "penn_return_ratio: a penn13 clip of at least 2 frames is needed, got {} frames of {} joints",
      xy.ndim() == 3 ? xy.size(0) : 0, xy.ndim() == 3 ? xy.size(1) : 0);
  const int64_t F = xy.size(0);
  const float* p = xy.data();
  // Hips 7, 8; shoulders 1, 2 (either side convention: only their midpoints are used).
  std::vector<double> pose(static_cast<size_t>(F * 26));
  double scale = 0;
  for (int64_t f = 0; f < F; ++f) {
    const float* q = p + f * 26;
    const double hx = 0.5 * (q[14] + q[16]), hy = 0.5 * (q[15] + q[17]);
    const double sx = 0.5 * (q[2] + q[4]) - hx, sy = 0.5 * (q[3] + q[5]) - hy;
    scale += std::sqrt(sx * sx + sy * sy);
    for (int j = 0; j < 13; ++j) {
      pose[static_cast<size_t>(f * 26 + 2 * j)] = q[2 * j] - hx;
      pose[static_cast<size_t>(f * 26 + 2 * j + 1)] = q[2 * j + 1] - hy;
    }
  }
  scale /= static_cast<double>(F);
  if (!(scale > 1e-6)) return 0;
  const auto dist = [&](int64_t a, int64_t b) {
    double d = 0;
    for (int i = 0; i < 26; ++i)
      d += std::abs(pose[static_cast<size_t>(a * 26 + i)] - pose[static_cast<size_t>(b * 26 + i)]);
    return d / (26 * scale);
  };
  double far = 0;
  for (int64_t f = 1; f < F; ++f) far = std::max(far, dist(0, f));
  return far > 1e-9 ? dist(0, F - 1) / far : 0;
}

KeypointClip repeat_repetitions(const KeypointClip& clip, int64_t times) {
  const Tensor xy = clip.xy.contiguous(), conf = clip.confidence.contiguous();
  M23_CHECK(
      xy.ndim() == 3 && xy.size(2) == 2 && xy.size(0) >= 2 && conf.shape() == Shape({xy.size(0), xy.size(1)}),
      "repeat_repetitions: a clip of at least 2 frames with its confidence is needed");
  M23_CHECK(times >= 1 && times <= 1000, "repeat_repetitions: times must be in [1, 1000], got {}", times);
  M23_CHECK(clip.set == geometry::KeypointSet::Penn13, "repeat_repetitions: penn13 clips only");
  const int64_t F = xy.size(0), J = xy.size(1), out_f = F + (times - 1) * (F - 1);
  const float* p = xy.data();
  const float* c = conf.data();
  const auto hips = [&](int64_t f, int a) {
    return 0.5f * (p[(f * J + 7) * 2 + a] + p[(f * J + 8) * 2 + a]);
  };
  const float drift[2] = {hips(F - 1, 0) - hips(0, 0), hips(F - 1, 1) - hips(0, 1)};
  KeypointClip out;
  out.set = clip.set;
  out.fps = clip.fps;
  out.xy = Tensor::zeros({out_f, J, 2});
  out.confidence = Tensor::zeros({out_f, J});
  float* o = out.xy.data();
  float* oc = out.confidence.data();
  int64_t g = 0;
  for (int64_t k = 0; k < times; ++k)
    for (int64_t f = k == 0 ? 0 : 1; f < F; ++f, ++g)
      for (int64_t j = 0; j < J; ++j) {
        for (int a = 0; a < 2; ++a)
          o[(g * J + j) * 2 + a] = p[(f * J + j) * 2 + a] + static_cast<float>(k) * drift[a];
        oc[g * J + j] = c[f * J + j];
      }
  return out;
}

const std::vector<std::string>& penn_actions() {
  static const std::vector<std::string> v = [] {
    std::vector<std::string> r;
    for (const auto& [k, _] : action_phrases()) r.push_back(k);
    return r;
  }();
  return v;
}

std::vector<Caption> penn_action_captions(std::string_view action) {
  const auto it = action_phrases().find(action);
  M23_CHECK(it != action_phrases().end(), "import-penn: unknown action '{}' (known: {})", action,
            fmt::join(penn_actions(), ", "));
  std::vector<Caption> out;
  for (const auto& t : it->second) out.push_back(Caption{t, "", 0, 0});
  return out;
}

int PennSideReport::verdict() const {
  const auto f = by_view.find("front"), b = by_view.find("back");
  if (f == by_view.end() || b == by_view.end() || f->second.frames == 0 || b->second.frames == 0) return 0;
  const double fs_ = f->second.shoulder_fraction(), bs = b->second.shoulder_fraction();
  const double fh = f->second.hip_fraction(), bh = b->second.hip_fraction();
  // Facing the camera, the subject's left is at larger image x.
  if (fs_ > 0.8 && fh > 0.8 && bs < 0.2 && bh < 0.2) return +1;
  if (fs_ < 0.2 && fh < 0.2 && bs > 0.8 && bh > 0.8) return -1;
  return 0;
}

std::string PennSideReport::describe() const {
  std::string s;
  for (const auto& [view, c] : by_view)
    s += fmt::format(
        "  {:5s}: {:6d} frames, stored left_shoulder at larger x in {:5.1f} %, left_hip in {:5.1f} %\n", view,
        c.frames, 100 * c.shoulder_fraction(), 100 * c.hip_fraction());
  return s;
}

PennSideReport penn_side_analysis(const PennAction& data) {
  PennSideReport r;
  for (size_t i = 0; i < data.clips().size(); ++i) {
    const KeypointClip k = data.clip(i, /*anatomical_sides=*/false);
    PennSideCount& c = r.by_view[data.clips()[i].pose_view];
    const float* xy = k.xy.data();
    const float* v = k.confidence.data();
    for (int64_t f = 0; f < k.xy.size(0); ++f) {
      const float* p = xy + f * 26;
      const float* q = v + f * 13;
      if (q[1] <= 0 || q[2] <= 0 || q[7] <= 0 || q[8] <= 0) continue;
      ++c.frames;
      c.shoulder_left_larger_x += p[1 * 2] > p[2 * 2] ? 1 : 0;
      c.hip_left_larger_x += p[7 * 2] > p[8 * 2] ? 1 : 0;
    }
  }
  return r;
}

Imported2D import_penn(const fs::path& dir, const PennImportOptions& o, PennSideReport* report) {
  const auto start = std::chrono::steady_clock::now();
  if (o.sides != "auto" && o.sides != "stored" && o.sides != "swap")
    throw OptionError("import-penn", "sides", fmt::format("must be auto, stored or swap, not '{}'", o.sides));
  const PennAction data(dir);
  const PennSideReport sides = penn_side_analysis(data);
  if (report) *report = sides;
  bool swap = o.sides == "swap";
  if (o.sides == "auto") {
    if (sides.verdict() == 0)
      throw OptionError(
          "import-penn", "sides",
          fmt::format("auto: {}: the left/right convention is not clear from the data (front/back "
                      "views):\n{}choose stored or swap",
                      dir.string(), sides.describe()));
    swap = sides.verdict() < 0;
  }
  std::vector<size_t> idx;
  if (o.only.empty()) {
    for (size_t i = 0; i < data.clips().size(); ++i) idx.push_back(i);
  } else {
    for (const auto& id : o.only) idx.push_back(data.find(id));
  }
  Imported2D out;
  std::vector<Clip2D> clips(idx.size());
  std::vector<char> keep(idx.size(), 0), outside(idx.size(), 0), repeated(idx.size(), 0);
  M23_CHECK(std::isfinite(o.repeat_seconds) && o.repeat_seconds >= 0 && o.repeat_seconds <= 3600 &&
                std::isfinite(o.repeat_max_return) && o.repeat_max_return >= 0,
            "import-penn: repeat seconds {} must be in [0, 3600] and the return ratio {} >= 0",
            o.repeat_seconds, o.repeat_max_return);
  for_each_clip(
      static_cast<int64_t>(idx.size()),
      [&](int64_t n) {
        const size_t i = idx[static_cast<size_t>(n)];
        const PennActionClipInfo& info = data.clips()[i];
        Clip2D& c = clips[static_cast<size_t>(n)];
        c.name = "penn_" + info.clip_id;
        c.keypoints = data.clip(i, swap);
        c.captions = penn_action_captions(info.action);
        const float* xy = c.keypoints.xy.data();
        for (int64_t e = 0; e < c.keypoints.xy.numel(); e += 2)
          if (xy[e] < 0 || xy[e + 1] < 0 || xy[e] > info.width + 1 || xy[e + 1] > info.height + 1) {
            outside[static_cast<size_t>(n)] = 1;
            break;
          }
        keep[static_cast<size_t>(n)] = o.min_frames <= 0 || info.num_frames >= o.min_frames;
        if (o.repeat_seconds > 0 && info.num_frames >= 2 &&
            std::find(penn_repetition_actions().begin(), penn_repetition_actions().end(), info.action) !=
                penn_repetition_actions().end()) {
          if (penn_return_ratio(c.keypoints) <= o.repeat_max_return) {
            const double want = o.repeat_seconds * c.keypoints.fps;
            const int64_t F = info.num_frames;
            int64_t times = 1;
            while (F + (times - 1) * (F - 1) < want) ++times;
            if (times > 1) {
              c.keypoints = repeat_repetitions(c.keypoints, times);
              repeated[static_cast<size_t>(n)] = 1;
            }
          } else {
            repeated[static_cast<size_t>(n)] = 2;
          }
        }
      },
      o.progress ? "import-penn" : "");
  std::vector<std::string> train;
  int64_t n_outside = 0, n_short = 0, n_dropped = 0, n_repeated = 0, n_not_repeated = 0;
  for (size_t n = 0; n < idx.size(); ++n) {
    const PennActionClipInfo& info = data.clips()[idx[n]];
    if (!keep[n]) {
      ++n_dropped;
      continue;
    }
    n_outside += outside[n];
    n_repeated += repeated[n] == 1;
    n_not_repeated += repeated[n] == 2;
    n_short += info.num_frames < 40 ? 1 : 0;
    (info.train || o.all_train ? train : out.splits.test).push_back(clips[n].name);
    out.summary.frames += clips[n].keypoints.xy.size(0);
    out.summary.motion_seconds += static_cast<double>(clips[n].keypoints.xy.size(0)) / clips[n].keypoints.fps;
    out.clips.push_back(std::move(clips[n]));
  }
  const Splits tv = make_splits(train, o.val_fraction, 0.0, o.seed);
  out.splits.train = tv.train;
  out.splits.val = tv.val;
  out.summary.clips = static_cast<int64_t>(out.clips.size());
  if (n_dropped) out.summary.skipped[fmt::format("shorter than {} frames", o.min_frames)] = n_dropped;
  out.summary.remarks["kept with keypoints outside the stated image"] = n_outside;
  out.summary.remarks["kept shorter than 40 frames"] = n_short;
  if (o.repeat_seconds > 0) {
    out.summary.remarks[fmt::format("repetitions played back to back to {} s", o.repeat_seconds)] =
        n_repeated;
    out.summary.remarks["repetition clips not ending where they start (kept once)"] = n_not_repeated;
  }
  out.licence = o.licence;
  out.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace m23::data
