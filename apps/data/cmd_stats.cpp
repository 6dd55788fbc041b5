// m23-data stats DIR [--json]
//   What a dataset in one of the two layouts (data/layout.h) holds: clips per split,
//   frames, hours, captions per clip, fps, joint set, and the problems found (missing or unreadable
//   files, names in two splits or in no split, non-finite values, bad Mean/Std, clips outside
//   HumanML3D's 40..199-frame range). Every clip is checked on its own, so one bad file is listed
//   instead of stopping the report. Reads only; exits 1 only when DIR is no dataset at all.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "apps/data/command.h"
#include "data/layout.h"
#include "data/layout_detail.h"
#include "geometry/keypoints.h"
#include "tensor/error.h"
#include "tensor/io_npy.h"

namespace {

using namespace m23;
using namespace m23::geometry;
using namespace m23::data;
namespace fs = std::filesystem;
using nlohmann::ordered_json;

struct StatsArgs {
  std::string dir;
  bool json = false;
};

struct Problems {
  std::map<std::string, int64_t> count;
  std::map<std::string, std::vector<std::string>> examples;
  void add(const std::string& kind, const std::string& example) {
    ++count[kind];
    if (examples[kind].size() < 3) examples[kind].push_back(example);
  }
};

// The first non-finite value of a tensor, as "frame F" or "" if all are finite.
std::string non_finite(const Tensor& t) {
  const float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i)
    if (!std::isfinite(p[i])) return fmt::format("frame {}", i / std::max<int64_t>(1, t.numel() / t.size(0)));
  return {};
}

void run_stats(const StatsArgs& a) {
  const fs::path dir = a.dir;
  const bool is3d = fs::is_directory(dir / "new_joints");
  const bool is2d = !is3d && fs::is_regular_file(dir / "meta.json");
  M23_CHECK(is3d || is2d, "stats: {}: neither the 3D layout (new_joints/) nor the 2D one (meta.json)", a.dir);
  Problems problems;
  ordered_json out;
  out["dir"] = a.dir;
  out["layout"] = is3d ? "humanml3d" : "keypoints2d";
  double fps = 20;
  std::string joint_set = "smpl22";
  int64_t joints_per_frame = 22;
  if (is2d) {
    const Meta2D m = read_meta2d(dir);  // an unreadable meta.json: no dataset to describe
    fps = m.fps;
    joint_set = keypoint_set_name(m.set);
    joints_per_frame = static_cast<int64_t>(keypoint_joint_names(m.set).size());
  }
  out["fps"] = fps;
  out["joint_set"] = joint_set;
  const bool has_texts = fs::is_directory(dir / "texts");
  if (!has_texts) problems.add("no texts/ directory (every clip uncaptioned)", (dir / "texts").string());

  // Splits.
  std::map<std::string, std::string> split_of;
  std::vector<std::string> names;
  std::set<std::string> name_set;
  ordered_json splits = ordered_json::object();
  for (const char* s : {"train", "val", "test"}) {
    if (!fs::exists(dir / (std::string(s) + ".txt"))) {
      problems.add("missing split file", std::string(s) + ".txt");
      continue;
    }
    const auto list = read_split(dir, s);
    splits[s] = list.size();
    for (const auto& n : list) {
      const auto [it, fresh] = split_of.emplace(n, s);
      if (!fresh) problems.add("name in two splits", fmt::format("{} ({}, {})", n, it->second, s));
      if (name_set.insert(n).second) names.push_back(n);
    }
  }
  if (fs::exists(dir / "all.txt")) {
    const auto all = read_split(dir, "all");
    splits["all"] = all.size();
    for (const auto& n : all) {
      if (!split_of.count(n)) problems.add("name in all.txt but in no split", n);
      if (name_set.insert(n).second) names.push_back(n);
    }
  }
  out["splits_listed"] = splits;

  // Clips, one by one.
  std::map<std::string, int64_t> clips_per_split, frames_per_split;
  int64_t clips = 0, frames = 0, min_f = 0, max_f = 0, captions = 0, uncaptioned = 0, subclip_captions = 0;
  int64_t min_c = 0, max_c = 0, outside_range = 0, low_conf = 0, conf_values = 0;
  double conf_sum = 0;
  const std::string jdir = is3d ? "new_joints" : "keypoints2d";
  for (const auto& n : names) {
    const fs::path jf = dir / jdir / (n + ".npy");
    if (!fs::is_regular_file(jf)) {
      problems.add("missing " + jdir + " file", jf.string());
      continue;
    }
    int64_t F = 0;
    try {
      const Tensor t = load_npy(jf);
      const bool shape_ok = is3d ? (t.ndim() == 3 && t.size(1) == 22 && t.size(2) == 3)
                                 : (t.ndim() == 3 && t.size(1) == joints_per_frame && t.size(2) == 2);
      if (!shape_ok || t.size(0) < 1) {
        problems.add("wrong shape", fmt::format("{} {}", jf.string(), t.shape()));
        continue;
      }
      if (const std::string bad = non_finite(t); !bad.empty())
        problems.add("non-finite values", jf.string() + " " + bad);
      F = t.size(0);
      if (is3d) {
        const fs::path vf = dir / "new_joint_vecs" / (n + ".npy");
        if (!fs::is_regular_file(vf)) {
          problems.add("missing new_joint_vecs file", vf.string());
        } else {
          const Tensor v = load_npy(vf);
          if (v.ndim() != 2 || v.size(1) != 263 || (v.size(0) != F && v.size(0) != F - 1))
            problems.add("new_joint_vecs shape does not match new_joints",
                         fmt::format("{} {}", vf.string(), v.shape()));
        }
        if (F < 40 || F >= 200) ++outside_range;
      } else {
        const fs::path cf = dir / "confidence" / (n + ".npy");
        if (!fs::is_regular_file(cf)) {
          problems.add("missing confidence file", cf.string());
        } else {
          const Tensor c = load_npy(cf);
          if (c.shape() != Shape({F, joints_per_frame})) {
            problems.add("confidence shape does not match keypoints",
                         fmt::format("{} {}", cf.string(), c.shape()));
          } else {
            const float* p = c.data();
            for (int64_t i = 0; i < c.numel(); ++i) {
              if (!(p[i] >= 0 && p[i] <= 1)) {
                problems.add("confidence outside [0, 1]", cf.string());
                break;
              }
              conf_sum += p[i];
              low_conf += p[i] <= 0.65f;  // SPEC §1: such joints do not count in the loss
              ++conf_values;
            }
          }
        }
      }
    } catch (const Error& e) {
      problems.add("unreadable file", e.what());
      continue;
    }
    int64_t nc = 0;
    if (has_texts) {
      const fs::path tf = dir / "texts" / (n + ".txt");
      if (!fs::is_regular_file(tf)) {
        problems.add("missing texts file", tf.string());
      } else {
        try {
          const auto caps = parse_captions(detail::read_text_file(tf, "stats"), tf.string());
          nc = static_cast<int64_t>(caps.size());
          for (const auto& c : caps) subclip_captions += !(c.start == 0 && c.end == 0);
        } catch (const Error& e) {
          problems.add("malformed texts file", e.what());
        }
      }
    }
    min_f = clips ? std::min(min_f, F) : F;
    max_f = clips ? std::max(max_f, F) : F;
    min_c = clips ? std::min(min_c, nc) : nc;
    max_c = clips ? std::max(max_c, nc) : nc;
    ++clips;
    frames += F;
    captions += nc;
    uncaptioned += nc == 0;
    const auto s = split_of.find(n);
    const std::string split = s == split_of.end() ? "none" : s->second;
    ++clips_per_split[split];
    frames_per_split[split] += F;
  }
  ordered_json per_split = ordered_json::object();
  for (const auto& [s, c] : clips_per_split)
    per_split[s] = {
        {"clips", c}, {"frames", frames_per_split[s]}, {"hours", frames_per_split[s] / fps / 3600}};
  out["clips"] = clips;
  out["per_split"] = per_split;
  out["frames"] = {{"total", frames},
                   {"min", min_f},
                   {"mean", clips ? static_cast<double>(frames) / clips : 0.0},
                   {"max", max_f}};
  out["hours"] = frames / fps / 3600;
  out["captions"] = {{"total", captions},
                     {"per_clip_mean", clips ? static_cast<double>(captions) / clips : 0.0},
                     {"per_clip_min", min_c},
                     {"per_clip_max", max_c},
                     {"clips_without", uncaptioned},
                     {"subclip_captions", subclip_captions}};
  if (is3d) {
    out["clips_outside_40_199_frames"] = outside_range;
    for (const char* f : {"Mean.npy", "Std.npy"}) {
      try {
        const Tensor t = load_npy(dir / f);
        if (t.shape() != Shape({263}))
          problems.add("Mean/Std shape", fmt::format("{} {}", f, t.shape()));
        else if (!non_finite(t).empty())
          problems.add("Mean/Std not finite", f);
        else if (std::string(f) == "Std.npy" && *std::min_element(t.data(), t.data() + 263) <= 0)
          problems.add("Std has a channel <= 0", f);
      } catch (const Error& e) {
        problems.add("Mean/Std missing or unreadable", e.what());
      }
    }
  } else if (conf_values > 0) {
    out["confidence"] = {{"mean", conf_sum / conf_values},
                         {"fraction_at_most_0.65", static_cast<double>(low_conf) / conf_values}};
  }
  ordered_json plist = ordered_json::array();
  for (const auto& [k, c] : problems.count)
    plist.push_back({{"problem", k}, {"count", c}, {"examples", problems.examples[k]}});
  out["problems"] = plist;

  if (a.json) {
    fmt::print("{}\n", out.dump(2));
    return;
  }
  fmt::print("{}: {} layout, {} fps, joint set {}\n", a.dir, out["layout"].get<std::string>(), fps,
             joint_set);
  fmt::print("clips: {} ({:.3g} h, {} frames; per clip min {} mean {:.1f} max {})\n", clips,
             frames / fps / 3600, frames, min_f, clips ? static_cast<double>(frames) / clips : 0.0, max_f);
  for (const auto& [s, c] : clips_per_split)
    fmt::print("  {:5}: {} clips, {:.3g} h\n", s, c, frames_per_split[s] / fps / 3600);
  fmt::print("captions: {} ({:.2f} per clip, min {} max {}; {} clips without; {} sub-clip captions)\n",
             captions, clips ? static_cast<double>(captions) / clips : 0.0, min_c, max_c, uncaptioned,
             subclip_captions);
  if (is3d) fmt::print("clips outside HumanML3D's 40..199 frames: {}\n", outside_range);
  if (out.contains("confidence"))
    fmt::print("confidence: mean {:.3f}, {:.1f}% at most 0.65\n", out["confidence"]["mean"].get<double>(),
               100 * out["confidence"]["fraction_at_most_0.65"].get<double>());
  if (problems.count.empty()) fmt::print("problems: none\n");
  for (const auto& [k, c] : problems.count) {
    fmt::print("problem: {} x{}", k, c);
    for (const auto& e : problems.examples[k]) fmt::print("\n    {}", e);
    fmt::print("\n");
  }
}

const m23::data_cli::Registrar kStats(
    "stats", "what a dataset (HumanML3D or 2D keypoint layout) holds, and its problems", [](CLI::App& sub) {
      auto a = std::make_shared<StatsArgs>();
      sub.add_option("DIR", a->dir, "dataset directory")->required();
      sub.add_flag("--json", a->json, "print one JSON object instead of text");
      sub.callback([a] { run_stats(*a); });
    });

}  // namespace
