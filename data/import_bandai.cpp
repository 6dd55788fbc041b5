#include "data/import_bandai.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include "geometry/bvh.h"
#include "geometry/resample.h"
#include "geometry/retarget.h"
#include "geometry/text_lines.h"
#include "tensor/error.h"
#include "tensor/io_common.h"

namespace m23::data {
using geometry::Bvh;
using geometry::bvh_world_positions;
using geometry::joint_map;
using geometry::positions_from_tensor;
using geometry::read_bvh;
using geometry::resample_rate;
using geometry::retarget_to_smpl22;

namespace fs = std::filesystem;

std::string BandaiClipInfo::name() const { return fs::path(file).stem().string(); }

std::vector<BandaiClipInfo> read_bandai_clips(const fs::path& dir) {
  const fs::path file = dir / "clips.tsv";
  return parse_bandai_clips(read_text_file_bounded(file, "import-bandai"), file.string());
}

std::vector<BandaiClipInfo> parse_bandai_clips(std::string text, const std::string& source) {
  const geometry::detail::TextLines t(std::move(text), "import-bandai", source);
  const std::vector<std::string_view> header = {"file", "dataset", "content", "style", "frames", "fps"};
  std::vector<BandaiClipInfo> clips;
  for (const geometry::detail::TextLine* row : t.table_rows(header)) {
    const geometry::detail::TextLine& l = *row;
    BandaiClipInfo c;
    c.file = l.words[0];
    c.dataset = l.words[1];
    c.content = l.words[2];
    c.style = l.words[3];
    c.frames = t.integer(l, 4, "frames");
    c.fps = t.number(l, 5, "fps");
    if (c.frames < 1 || c.fps <= 0) t.fail(l.number, "frames and fps must be positive");
    const auto& contents = bandai_contents();
    const auto& styles = bandai_styles();
    if (std::find(contents.begin(), contents.end(), c.content) == contents.end())
      t.fail(l.number, fmt::format("unknown content '{}'", c.content));
    if (std::find(styles.begin(), styles.end(), c.style) == styles.end())
      t.fail(l.number, fmt::format("unknown style '{}'", c.style));
    clips.push_back(std::move(c));
  }
  return clips;
}

Imported3D import_bandai(const fs::path& dir, const BandaiImportOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  std::vector<BandaiClipInfo> clips = read_bandai_clips(dir);
  if (!o.only.empty()) {
    std::set<std::string> want(o.only.begin(), o.only.end());
    std::vector<BandaiClipInfo> kept;
    for (auto& c : clips)
      if (want.erase(c.name())) kept.push_back(std::move(c));
    M23_CHECK(want.empty(), "import-bandai: {}: no clip '{}' in clips.tsv", (dir / "clips.tsv").string(),
              *want.begin());
    clips = std::move(kept);
  }
  for (const auto& h : o.holdout_contents) {
    const auto& contents = bandai_contents();
    if (std::find(contents.begin(), contents.end(), h) == contents.end())
      throw OptionError("import-bandai", "holdout_contents",
                        fmt::format("unknown content '{}' (known: {})", h, fmt::join(contents, ", ")));
  }
  const int64_t n = static_cast<int64_t>(clips.size());
  std::vector<std::vector<Clip3D>> parts(clips.size());
  for_each_clip(
      n,
      [&](int64_t i) {
        const BandaiClipInfo& c = clips[static_cast<size_t>(i)];
        const fs::path file = dir / c.file;
        const Bvh b = read_bvh(file);
        M23_CHECK(b.num_frames >= 2, "import-bandai: {}: {} frames (at least 2 needed)", file.string(),
                  b.num_frames);
        Tensor joints =
            retarget_to_smpl22(bvh_world_positions(b), b.joint_names(), joint_map("bandai"), file.string());
        // Frame times are stored rounded ("0.0333333"): snap to the whole rate, as bvh2joints does.
        double src = b.fps();
        if (std::abs(src - std::round(src)) < 1e-3) src = std::round(src);
        if (std::abs(src - o.fps) > 1e-9 * o.fps) joints = resample_rate(joints, src, o.fps);
        Clip3D clip;
        clip.name = c.name();
        clip.fps = o.fps;
        clip.joints = positions_from_tensor(joints, file.string());
        clip.captions = bandai_captions(c.dataset, c.content, c.style, clip.name);
        parts[static_cast<size_t>(i)] = split_long_clip(std::move(clip), o.max_seconds);
      },
      o.progress ? "import-bandai" : "");

  Imported3D out;
  std::vector<std::string> split_names;
  std::vector<std::pair<std::string, std::string>> parent;
  const std::set<std::string> holdout(o.holdout_contents.begin(), o.holdout_contents.end());
  int64_t segmented = 0;
  for (size_t i = 0; i < clips.size(); ++i) {
    const bool held = holdout.count(clips[i].content) > 0;
    if (!held) split_names.push_back(clips[i].name());
    if (parts[i].size() > 1) ++segmented;
    for (auto& s : parts[i]) {
      out.summary.frames += s.joints.frames;
      out.summary.motion_seconds += static_cast<double>(s.joints.frames) / s.fps;
      if (held)
        out.holdout.push_back(s.name);
      else
        parent.emplace_back(s.name, clips[i].name());
      out.clips.push_back(std::move(s));
    }
  }
  out.splits = expand_splits(make_splits(split_names, o.val_fraction, o.test_fraction, o.seed), parent);
  out.summary.clips = static_cast<int64_t>(out.clips.size());
  const int64_t short_clips = std::count_if(out.clips.begin(), out.clips.end(),
                                            [](const Clip3D& c) { return c.joints.frames < 2 * c.fps; });
  if (short_clips > 0)
    out.summary.remarks["kept shorter than 2 s (HumanML3D's loader skips them)"] = short_clips;
  if (segmented > 0)
    out.summary
        .remarks[fmt::format("takes (of {}) split into segments under {:g} s", clips.size(), o.max_seconds)] =
        segmented;
  if (!out.holdout.empty())
    out.summary.remarks["held out (holdout.txt)"] = static_cast<int64_t>(out.holdout.size());
  out.licence = o.licence;
  out.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace m23::data
