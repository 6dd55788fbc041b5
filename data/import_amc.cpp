#include "tensor/io_common.h"
#include "data/import_amc.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "geometry/amc.h"
#include "geometry/resample.h"
#include "geometry/retarget.h"
#include "tensor/error.h"

namespace m23::data {
using geometry::Amc;
using geometry::amc_joint_names;
using geometry::amc_world_positions;
using geometry::Asf;
using geometry::joint_map;
using geometry::map_to_smpl22;
using geometry::positions_from_tensor;
using geometry::read_amc;
using geometry::read_asf;
using geometry::resample_rate;
using geometry::to_humanml3d_convention;

namespace fs = std::filesystem;

namespace {

bool has_ext(const fs::path& p, std::string_view ext) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e == ext;
}

bool all_digits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}

std::string trim(std::string_view s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  const size_t e = s.find_last_not_of(" \t\r");
  return std::string(s.substr(b, e - b + 1));
}

}  // namespace

std::string hdm05_class(std::string_view stem) {
  // HDM_<actor>_<class>_<take>[_<fps>]: take and fps are digits.
  if (stem.substr(0, 4) != "HDM_") return {};
  std::vector<std::string_view> parts;
  size_t b = 0;
  for (size_t i = 0; i <= stem.size(); ++i)
    if (i == stem.size() || stem[i] == '_') {
      parts.push_back(stem.substr(b, i - b));
      b = i + 1;
    }
  if (parts.size() < 4) return {};
  size_t last = parts.size();
  while (last > 3 && all_digits(parts[last - 1])) --last;
  if (last == parts.size()) return {};  // no take number
  std::string cls;
  for (size_t i = 2; i < last; ++i) {
    if (i > 2) cls += '_';
    cls.append(parts[i]);
  }
  return cls;
}

AmcLabels parse_amc_labels(std::string_view text, std::string_view source) {
  AmcLabels labels;
  std::map<std::string, int64_t> first_line;
  int64_t number = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') {
      if (end == text.size()) break;
      continue;
    }
    std::vector<std::string> fields;
    size_t b = 0;
    for (size_t i = 0; i <= line.size(); ++i)
      if (i == line.size() || line[i] == '\t') {
        fields.push_back(trim(line.substr(b, i - b)));
        b = i + 1;
      }
    M23_CHECK(fields.size() >= 2,
              "labels: {}:{}: expected KEY<TAB>caption[<TAB>caption ...], got no tab-separated caption",
              source, number);
    M23_CHECK(!fields[0].empty(), "labels: {}:{}: empty key", source, number);
    std::string key = fields[0];
    if (has_ext(key, ".amc")) key.resize(key.size() - 4);
    std::vector<std::string> caps;
    for (size_t i = 1; i < fields.size(); ++i) {
      M23_CHECK(!fields[i].empty(), "labels: {}:{}: empty caption (field {})", source, number, i + 1);
      M23_CHECK(fields[i].find('#') == std::string::npos,
                "labels: {}:{}: a caption may not contain '#' (the texts/ field separator)", source, number);
      caps.push_back(fields[i]);
    }
    const auto [it, fresh] = first_line.emplace(key, number);
    M23_CHECK(fresh, "labels: {}:{}: key '{}' already given on line {}", source, number, fields[0],
              it->second);
    labels[key] = std::move(caps);
    if (end == text.size()) break;
  }
  return labels;
}

AmcLabels read_amc_labels(const fs::path& file) {
  return parse_amc_labels(read_text_file_bounded(file, "labels"), file.string());
}

std::vector<AmcEntry> find_amc_entries(const fs::path& tree, const AmcLabels& labels,
                                       std::vector<AmcEntry>* unlabelled) {
  std::error_code ec;
  M23_CHECK(fs::is_directory(tree, ec), "import-amc: {}: not a directory", tree.string());
  std::vector<fs::path> amcs;
  std::map<fs::path, std::vector<fs::path>> asfs;  // directory -> its ASF files
  for (fs::recursive_directory_iterator it(tree, ec), end; it != end; it.increment(ec)) {
    M23_CHECK(!ec, "import-amc: {}: {}", tree.string(), ec.message());
    if (!it->is_regular_file()) continue;
    if (has_ext(it->path(), ".amc")) amcs.push_back(it->path());
    if (has_ext(it->path(), ".asf")) asfs[it->path().parent_path()].push_back(it->path());
  }
  std::sort(amcs.begin(), amcs.end());
  M23_CHECK(!amcs.empty(), "import-amc: {}: no .amc files in the tree", tree.string());
  std::vector<AmcEntry> out;
  std::map<std::string, fs::path> names;
  const fs::path root = fs::weakly_canonical(tree);
  for (const auto& amc : amcs) {
    AmcEntry e;
    e.amc = amc;
    e.name = amc.stem().string();
    e.relative = fs::relative(amc, tree).generic_string();
    const auto [it, fresh] = names.emplace(e.name, amc);
    M23_CHECK(fresh, "import-amc: {} and {} have the same name '{}' (clip names are the file stems)",
              it->second.string(), amc.string(), e.name);
    // The skeleton: nearest directory (the AMC's, then its parents up to the tree) with a match.
    for (fs::path dir = amc.parent_path();; dir = dir.parent_path()) {
      const auto a = asfs.find(dir);
      if (a != asfs.end()) {
        size_t best = 0;
        for (const auto& asf : a->second) {
          const std::string stem = asf.stem().string();
          if (e.name.size() > stem.size() && e.name.compare(0, stem.size(), stem) == 0 &&
              e.name[stem.size()] == '_' && stem.size() > best) {
            best = stem.size();
            e.asf = asf;
          }
        }
        if (e.asf.empty() && a->second.size() == 1) e.asf = a->second[0];
        if (!e.asf.empty()) break;
      }
      if (fs::weakly_canonical(dir) == root || dir == dir.parent_path()) break;
    }
    M23_CHECK(
        !e.asf.empty(),
        "import-amc: {}: no skeleton: no .asf named like the file's prefix (HDM_bd.asf for HDM_bd_*.amc, "
        "01.asf for 01_*.amc) and no single .asf in its directory or above it in the tree",
        amc.string());
    // Captions: labels by relative path (with or without .amc), by HDM05 class, then the table.
    std::string rel = e.relative;
    if (has_ext(rel, ".amc")) rel.resize(rel.size() - 4);
    const std::string cls = hdm05_class(e.name);
    if (auto l = labels.find(rel); l != labels.end())
      e.captions = l->second;
    else if (auto n = labels.find(e.name); n != labels.end())
      e.captions = n->second;
    else if (auto c = cls.empty() ? labels.end() : labels.find(cls); c != labels.end())
      e.captions = c->second;
    else if (!cls.empty())
      e.captions = hdm05_class_captions(cls);
    if (e.captions.empty()) {
      if (unlabelled) unlabelled->push_back(e);
      continue;
    }
    out.push_back(std::move(e));
  }
  return out;
}

Imported3D import_amc(const fs::path& tree, const AmcImportOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  const AmcLabels labels = o.labels.empty() ? AmcLabels{} : read_amc_labels(o.labels);
  std::vector<AmcEntry> unlabelled;
  const std::vector<AmcEntry> entries = find_amc_entries(tree, labels, &unlabelled);
  if (!unlabelled.empty() && !o.skip_unlabelled) {
    std::vector<std::string> what;
    for (size_t i = 0; i < unlabelled.size() && i < 5; ++i) {
      const std::string cls = hdm05_class(unlabelled[i].name);
      what.push_back(cls.empty() ? unlabelled[i].relative
                                 : fmt::format("{} (class {})", unlabelled[i].relative, cls));
    }
    throw OptionError(
        "import-amc", "labels",
        fmt::format("{} file(s) without captions: {}{}: give them captions in a labels file "
                    "(KEY<TAB>caption, KEY = the path or the class) or skip the unlabelled files",
                    unlabelled.size(), fmt::join(what, ", "), unlabelled.size() > 5 ? ", ..." : ""));
  }
  M23_CHECK(!entries.empty(),
            "import-amc: {}: no labelled .amc files ({} unlabelled skipped), nothing to import",
            tree.string(), unlabelled.size());
  // One skeleton per ASF file, read once.
  std::map<fs::path, Asf> skeletons;
  for (const auto& e : entries)
    if (!skeletons.count(e.asf)) skeletons.emplace(e.asf, read_asf(e.asf));

  const int64_t n = static_cast<int64_t>(entries.size());
  std::vector<std::vector<Clip3D>> parts(entries.size());
  for_each_clip(
      n,
      [&](int64_t i) {
        const AmcEntry& e = entries[static_cast<size_t>(i)];
        const Asf& asf = skeletons.at(e.asf);
        const Amc amc = read_amc(e.amc, asf);
        M23_CHECK(amc.num_frames >= 2, "import-amc: {}: {} frames (at least 2 needed)", e.amc.string(),
                  amc.num_frames);
        // amc_world_positions is in metres already (scale 1).
        Tensor joints = to_humanml3d_convention(map_to_smpl22(
            amc_world_positions(asf, amc), amc_joint_names(asf), joint_map("cmu"), 1.0, e.asf.string()));
        if (std::abs(o.source_fps - o.fps) > 1e-9 * o.fps) joints = resample_rate(joints, o.source_fps, o.fps);
        M23_CHECK(joints.size(0) >= 2, "import-amc: {}: {} frames at {:g} fps are too short for {:g} fps",
                  e.amc.string(), amc.num_frames, o.source_fps, o.fps);
        Clip3D clip;
        clip.name = e.name;
        clip.fps = o.fps;
        clip.joints = positions_from_tensor(joints, e.amc.string());
        for (const auto& c : e.captions) clip.captions.push_back(Caption{c, "", 0, 0});
        parts[static_cast<size_t>(i)] = split_long_clip(std::move(clip), o.max_seconds);
      },
      o.progress ? "import-amc" : "");

  Imported3D out;
  std::vector<std::string> names;
  std::vector<std::pair<std::string, std::string>> parent;
  int64_t segmented = 0;
  for (size_t i = 0; i < entries.size(); ++i) {
    names.push_back(entries[i].name);
    if (parts[i].size() > 1) ++segmented;
    for (auto& s : parts[i]) {
      out.summary.frames += s.joints.frames;
      out.summary.motion_seconds += static_cast<double>(s.joints.frames) / s.fps;
      parent.emplace_back(s.name, entries[i].name);
      out.clips.push_back(std::move(s));
    }
  }
  out.splits = expand_splits(make_splits(names, o.val_fraction, o.test_fraction, o.seed), parent);
  out.summary.clips = static_cast<int64_t>(out.clips.size());
  const int64_t short_clips = std::count_if(out.clips.begin(), out.clips.end(),
                                            [](const Clip3D& c) { return c.joints.frames < 2 * c.fps; });
  if (short_clips > 0)
    out.summary.remarks["kept shorter than 2 s (HumanML3D's loader skips them)"] = short_clips;
  if (!unlabelled.empty()) out.summary.skipped["unlabelled"] = static_cast<int64_t>(unlabelled.size());
  if (segmented > 0)
    out.summary.remarks[fmt::format("files (of {}) split into segments under {:g} s", entries.size(),
                                    o.max_seconds)] = segmented;
  out.licence = o.licence;
  out.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace m23::data
