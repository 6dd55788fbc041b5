#include "data/merge2d.h"

#include <chrono>
#include <map>
#include <set>
#include <string>

#include <fmt/format.h>

#include "tensor/error.h"

namespace m23::data {

namespace fs = std::filesystem;

Imported2D merge2d(const std::vector<fs::path>& inputs) {
  const auto start = std::chrono::steady_clock::now();
  M23_CHECK(inputs.size() >= 2, "merge2d: needs at least two 2D datasets, got {}", inputs.size());
  std::vector<Meta2D> metas;
  for (const fs::path& in : inputs) metas.push_back(read_meta2d(in));
  bool same_set = true;
  for (const Meta2D& m : metas) {
    same_set = same_set && m.set == metas[0].set;
    M23_CHECK(m.fps == metas[0].fps, "merge2d: {} is at {} fps but {} at {} fps (resample one first)",
              inputs[&m - metas.data()].string(), m.fps, inputs[0].string(), metas[0].fps);
  }
  Imported2D out;
  std::map<std::string, size_t> owner;  // clip name -> input index
  std::vector<std::string> licences;
  for (size_t k = 0; k < inputs.size(); ++k) {
    const fs::path& in = inputs[k];
    const Splits s{read_split(in, "train"), read_split(in, "val"), read_split(in, "test")};
    std::set<std::string> listed;
    for (const auto* v : {&s.train, &s.val, &s.test}) listed.insert(v->begin(), v->end());
    std::vector<Clip2D> clips = read_clips2d(in, "all");
    for (Clip2D& c : clips) {
      const auto [it, fresh] = owner.emplace(c.name, k);
      M23_CHECK(fresh, "merge2d: clip '{}' is in both {} and {} (names must be unique)", c.name,
                inputs[it->second].string(), in.string());
      if (!same_set && c.keypoints.set != geometry::KeypointSet::Smpl22) {
        const geometry::Smpl22Keypoints m = geometry::to_smpl22(c.keypoints);
        c.keypoints =
            geometry::KeypointClip{geometry::KeypointSet::Smpl22, m.xy, m.confidence, c.keypoints.fps};
      }
      out.summary.frames += c.keypoints.xy.shape()[0];
      out.summary.motion_seconds += static_cast<double>(c.keypoints.xy.shape()[0]) / c.keypoints.fps;
      if (!listed.count(c.name)) ++out.summary.remarks["in no split of its input"];
      out.clips.push_back(std::move(c));
    }
    for (const auto& n : s.train) out.splits.train.push_back(n);
    for (const auto& n : s.val) out.splits.val.push_back(n);
    for (const auto& n : s.test) out.splits.test.push_back(n);
    const std::string l = read_licence(in);
    const std::string label =
        in.filename().empty() ? in.parent_path().filename().string() : in.filename().string();
    licences.push_back(fmt::format("{}: {}", label, l.empty() ? "none recorded" : l));
  }
  out.summary.clips = static_cast<int64_t>(out.clips.size());
  std::string licence;
  for (const auto& l : licences) licence += (licence.empty() ? "" : " | ") + l;
  M23_CHECK(licence.size() <= kMaxLicence,
            "merge2d: the inputs' licences together are {} characters, more than licence.txt holds ({})",
            licence.size(), kMaxLicence);
  out.licence = licence;
  out.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace m23::data
