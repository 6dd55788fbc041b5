#include "data/layout.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <unordered_map>
#include <unordered_set>
#include <xtensor/xadapt.hpp>
#include <xtensor/xmath.hpp>
#include <xtensor/xtensor.hpp>
#include <xtensor/xview.hpp>

#include "data/layout_detail.h"
#include "data/stager.h"
#include "geometry/humanml3d.h"
#include "geometry/resample.h"
#include "geometry/skeleton.h"
#include "geometry/text_lines.h"
#include "tensor/error.h"
#include "tensor/hash.h"
#include "tensor/io_common.h"
#include "tensor/io_npy.h"
#include "text/utf8.h"

namespace m23::data {
using geometry::joints_to_features;
using geometry::keypoint_joint_names;
using geometry::keypoint_set;
using geometry::keypoint_set_name;
using geometry::KeypointClip;
using geometry::KeypointSet;
using geometry::kSmpl22Joints;
using geometry::Positions;
using geometry::positions_from_tensor;
using geometry::resample_rate;
using geometry::to_smpl22;
using geometry::to_tensor;
using geometry::Vec3;
namespace hml = geometry::hml;

namespace fs = std::filesystem;

namespace detail {

void check_name(const std::string& name, std::string_view op) {
  M23_CHECK(!name.empty(), "{}: a clip has an empty name", op);
  for (char c : name)
    M23_CHECK(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-',
              "{}: clip name '{}' has a character other than [A-Za-z0-9_.-]", op, name);
  M23_CHECK(name != "." && name != "..", "{}: clip name '{}' is not a file name", op, name);
}

// Files inside a staging directory are written plainly (no per-file temp + fsync: the directory
// as a whole appears atomically at commit(), after one syncfs). Per-file fsync made a 300-clip
// dataset take 7.5-9.4 s instead of 1.0-1.3 s (loaded 2-core machine).
void write_text_file(const fs::path& path, std::string_view op, const std::string& content) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  out.close();
  M23_CHECK(out.good(), "{}: {}: cannot write", op, path.string());
}

void write_npy_file(const fs::path& path, std::string_view op, const Tensor& t) {
  const std::vector<uint8_t> bytes = encode_npy(HostArray::from_tensor(t));
  write_text_file(path, op, std::string(bytes.begin(), bytes.end()));
}

std::string read_text_file(const fs::path& path, std::string_view op) {
  return read_text_file_bounded(path, op);
}

void write_splits(const fs::path& dir, std::string_view op, const std::vector<std::string>& all,
                  const Splits& splits) {
  std::unordered_set<std::string> known(all.begin(), all.end());
  M23_CHECK(known.size() == all.size(), "{}: clip names are not unique", op);
  std::unordered_map<std::string, const char*> seen;
  const auto write = [&](const char* split, const std::vector<std::string>& names) {
    std::string s;
    for (const auto& n : names) {
      M23_CHECK(known.count(n), "{}: {} split names '{}', which is not one of the clips", op, split, n);
      const auto [it, fresh] = seen.emplace(n, split);
      M23_CHECK(fresh, "{}: clip '{}' is in both the {} and the {} split", op, n, it->second, split);
      s += n + "\n";
    }
    write_text_file(dir / (std::string(split) + ".txt"), op, s);
  };
  write("train", splits.train);
  write("val", splits.val);
  write("test", splits.test);
  std::string s;
  for (const auto& n : all) s += n + "\n";
  write_text_file(dir / "all.txt", op, s);
}

void write_texts(const fs::path& dir, std::string_view op, const std::string& name,
                 const std::vector<Caption>& captions) {
  for (const Caption& c : captions) {
    M23_CHECK(c.text.find_first_of("\n\r") == std::string::npos,
              "{}: clip '{}': caption '{}' has a line break", op, name, c.text);
    M23_CHECK(c.tokens.find_first_of("\n\r#") == std::string::npos,
              "{}: clip '{}': tokens '{}' have a line break or '#'", op, name, c.tokens);
    M23_CHECK(std::isfinite(c.start) && std::isfinite(c.end) && c.start >= 0 && c.end >= 0,
              "{}: clip '{}': caption '{}' has start/end {}/{} (seconds, >= 0)", op, name, c.text, c.start,
              c.end);
    M23_CHECK((c.start == 0 && c.end == 0) || c.end > c.start,
              "{}: clip '{}': caption '{}' ends ({} s) before it starts ({} s)", op, name, c.text, c.end,
              c.start);
  }
  write_text_file(dir / "texts" / (name + ".txt"), op, format_captions(captions));
}

std::vector<std::string> split_names(const fs::path& dir, std::string_view split, std::string_view op) {
  if (split == "all" && !fs::exists(dir / "all.txt")) {
    // HumanML3D copies without all.txt (../shared/data/humanml3d_sample): the union of the three.
    std::vector<std::string> names;
    std::unordered_set<std::string> seen;
    bool any = false;
    for (const char* s : {"train", "val", "test"}) {
      if (!fs::exists(dir / (std::string(s) + ".txt"))) continue;
      any = true;
      for (auto& n : read_split(dir, s))
        if (seen.insert(n).second) names.push_back(std::move(n));
    }
    M23_CHECK(any, "{}: {}: no all.txt, train.txt, val.txt or test.txt", op, dir.string());
    return names;
  }
  return read_split(dir, split);
}

bool length_ok(int64_t frames, const ReadOptions& o) {
  return !(o.min_frames > 0 && frames < o.min_frames) && !(o.max_frames > 0 && frames >= o.max_frames);
}

void note_missing(ReadReport& r, const fs::path& file) {
  ++r.missing;
  if (r.missing_examples.size() < 5) r.missing_examples.push_back(file.string());
}

}  // namespace detail

using namespace detail;

// ---- captions ----

std::string format_seconds(double s) {
  std::string v = fmt::format("{}", s);
  if (v.find_first_of(".en") == std::string::npos) v += ".0";  // HumanML3D writes 0.0, 2.0
  return v;
}

std::string format_captions(const std::vector<Caption>& captions) {
  std::string s;
  for (const Caption& c : captions) {
    const std::string tokens = c.tokens.empty() ? caption_pos_tokens(c.text) : c.tokens;
    s += fmt::format("{}#{}#{}#{}\n", c.text, tokens, format_seconds(c.start), format_seconds(c.end));
  }
  return s;
}

std::vector<Caption> parse_captions(std::string_view text, std::string_view source) {
  std::vector<Caption> out;
  int64_t line_no = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    std::string_view line = text.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t'))
      line.remove_suffix(1);
    while (!line.empty() && (line.front() == ' ' || line.front() == '\t')) line.remove_prefix(1);
    if (line.empty()) continue;
    text::check_utf8(line, fmt::format("read captions: {}:{}", source, line_no));
    // Fields from the right: a caption may itself contain '#', the other three never do.
    std::vector<std::string_view> f;
    std::string_view rest = line;
    for (int k = 0; k < 3; ++k) {
      const size_t h = rest.rfind('#');
      M23_CHECK(h != std::string_view::npos,
                "read captions: {}:{}: expected caption#tokens#start#end, got '{}'", source, line_no, line);
      f.push_back(rest.substr(h + 1));
      rest = rest.substr(0, h);
    }
    Caption c;
    c.text = std::string(rest);
    c.tokens = std::string(f[2]);
    double t[2];
    for (int k = 0; k < 2; ++k) {
      const std::string_view v = f[static_cast<size_t>(1 - k)];
      if (v == "nan" || v == "NaN") {
        t[k] = 0;  // HumanML3D's loader: nan -> 0.0
        continue;
      }
      M23_CHECK(geometry::detail::parse_double(v, t[k]) && t[k] >= 0,
                "read captions: {}:{}: {} '{}' is not a time in seconds >= 0", source, line_no,
                k == 0 ? "start" : "end", v);
    }
    c.start = t[0];
    c.end = t[1];
    out.push_back(std::move(c));
  }
  return out;
}

std::vector<std::string> read_split(const fs::path& dir, std::string_view split) {
  const fs::path file = dir / (std::string(split) + ".txt");
  M23_CHECK(fs::is_regular_file(file), "read split: {}: no such split file", file.string());
  const std::string text = read_text_file(file, "read split");
  std::vector<std::string> names;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const size_t a = line.find_first_not_of(" \t\r");
    if (a == std::string::npos) continue;
    const size_t b = line.find_last_not_of(" \t\r");
    names.push_back(line.substr(a, b - a + 1));
  }
  return names;
}

// ---- statistics ----

MeanStd feature_mean_std(const std::vector<Tensor>& features) {
  constexpr size_t D = hml::kDim;
  // Each clip's (N, D) rows are viewed in place (xt::adapt, no copy) and reduced over rows in double;
  // two passes, as numpy's std (population, ddof 0) of the rows around their mean.
  std::vector<Tensor> rows_of;
  rows_of.reserve(features.size());
  size_t rows = 0;
  for (const Tensor& t : features) {
    M23_CHECK(t.ndim() == 2 && t.size(1) == static_cast<int64_t>(D),
              "feature_mean_std: features must be (N, {}), got {}", D, t.shape());
    rows_of.push_back(t.contiguous());
    rows += static_cast<size_t>(t.size(0));
  }
  M23_CHECK(rows > 0, "feature_mean_std: no feature rows");
  const auto view = [&](const Tensor& c) {
    const std::array<size_t, 2> shape = {static_cast<size_t>(c.size(0)), D};
    return xt::adapt(c.data(), shape[0] * D, xt::no_ownership(), shape);
  };
  xt::xtensor<double, 1> sum = xt::zeros<double>({D});
  for (const Tensor& c : rows_of) sum += xt::sum(xt::cast<double>(view(c)), {0});
  const xt::xtensor<double, 1> mean = sum / static_cast<double>(rows);
  xt::xtensor<double, 1> sq = xt::zeros<double>({D});
  for (const Tensor& c : rows_of) sq += xt::sum(xt::square(xt::cast<double>(view(c)) - mean), {0});
  const xt::xtensor<double, 1> channel_sd = xt::sqrt(sq / static_cast<double>(rows));
  // One std per block (HumanML3D's cal_mean_variance), the clamp of a constant block.
  xt::xtensor<double, 1> sd = xt::zeros<double>({D});
  const size_t blocks[] = {hml::kRootRotVel, hml::kRootLinVel, hml::kRootY, hml::kRic,
                           hml::kRot,        hml::kVel,        hml::kFeet,  D};
  for (size_t b = 0; b + 1 < std::size(blocks); ++b) {
    const double s = xt::mean(xt::view(channel_sd, xt::range(blocks[b], blocks[b + 1])))();
    xt::view(sd, xt::range(blocks[b], blocks[b + 1])) = s < kMinStd ? 1.0 : s;
  }
  const auto as_tensor = [](const xt::xtensor<double, 1>& v) {
    const xt::xtensor<float, 1> f = xt::cast<float>(v);
    return Tensor::from_vector({static_cast<int64_t>(f.size())}, std::vector<float>(f.begin(), f.end()));
  };
  return {as_tensor(mean), as_tensor(sd)};
}

// ---- splits ----

Splits make_splits(const std::vector<std::string>& names, double val_fraction, double test_fraction,
                   uint64_t seed) {
  M23_CHECK(val_fraction >= 0 && test_fraction >= 0 && val_fraction + test_fraction <= 1,
            "make_splits: fractions val {} and test {} must be >= 0 with a sum <= 1", val_fraction,
            test_fraction);
  const std::unordered_set<std::string> all(names.begin(), names.end());
  Splits s;
  for (const auto& n : names) {
    std::string_view key = n;
    if (key.size() > 1 && key[0] == 'M' && all.count(std::string(key.substr(1)))) key.remove_prefix(1);
    const double u = static_cast<double>(mix64(fnv1a(key) ^ mix64(seed)) >> 11) * 0x1p-53;
    (u < test_fraction ? s.test : u < test_fraction + val_fraction ? s.val : s.train).push_back(n);
  }
  return s;
}

// ---- 3D ----

void write_dataset3d(const fs::path& dir, const std::vector<Clip3D>& clips, const Splits& splits) {
  StagingDir stage(dir, "write_dataset3d");
  detail::write_dataset3d_files(stage.path(), clips, splits);
  stage.commit();
}

void write_dataset2d(const fs::path& dir, const std::vector<Clip2D>& clips, const Splits& splits) {
  StagingDir stage(dir, "write_dataset2d");
  detail::write_dataset2d_files(stage.path(), clips, splits);
  stage.commit();
}

void detail::write_dataset3d_files(const fs::path& tmp, const std::vector<Clip3D>& clips,
                                   const Splits& splits) {
  const char* op = "write_dataset3d";
  std::vector<std::string> names;
  for (const Clip3D& c : clips) {
    check_name(c.name, op);
    M23_CHECK(c.fps > 0 && std::isfinite(c.fps), "{}: clip '{}': fps {} must be > 0", op, c.name, c.fps);
    M23_CHECK(c.joints.joints == kSmpl22Joints && c.joints.frames >= 1 &&
                  c.joints.data.size() == static_cast<size_t>(c.joints.frames * c.joints.joints),
              "{}: clip '{}': joints must be (F, 22, 3), got ({}, {})", op, c.name, c.joints.frames,
              c.joints.joints);
    for (size_t i = 0; i < c.joints.data.size(); ++i)
      M23_CHECK(c.joints.data[i].allFinite(), "{}: clip '{}': frame {} joint {} is not finite", op, c.name,
                i / kSmpl22Joints, i % kSmpl22Joints);
    names.push_back(c.name);
  }
  for (const char* sub : {"new_joints", "new_joint_vecs", "texts"}) fs::create_directory(tmp / sub);
  write_splits(tmp, op, names, splits);
  const std::unordered_set<std::string> train(splits.train.begin(), splits.train.end());
  std::vector<Tensor> train_features, all_features;
  for (const Clip3D& c : clips) {
    Tensor j = to_tensor(c.joints);
    if (c.fps != 20.0) j = resample_rate(j, c.fps, 20.0);
    M23_CHECK(j.size(0) >= 2, "{}: clip '{}': {} frames at 20 fps, need at least 2 for the features", op,
              c.name, j.size(0));
    const Tensor feat = joints_to_features(j);
    write_npy_file(tmp / "new_joints" / (c.name + ".npy"), op, j);
    write_npy_file(tmp / "new_joint_vecs" / (c.name + ".npy"), op, feat);
    write_texts(tmp, op, c.name, c.captions);
    (train.count(c.name) ? train_features : all_features).push_back(feat);
  }
  if (train_features.empty()) train_features = all_features;
  if (!train_features.empty()) {
    const MeanStd ms = feature_mean_std(train_features);
    write_npy_file(tmp / "Mean.npy", op, ms.mean);
    write_npy_file(tmp / "Std.npy", op, ms.std);
  }
}

namespace {

// A float32 array of the given shape (-1 = any extent) from `file`, finite; errors name the file.
Tensor load_checked(const fs::path& file, const char* op, std::initializer_list<int64_t> dims) {
  const Tensor t = load_npy(file);
  bool ok = t.ndim() == static_cast<int>(dims.size());
  int d = 0;
  for (int64_t e : dims) {
    ok = ok && (e < 0 || t.size(d) == e);
    ++d;
  }
  std::string want;
  for (int64_t e : dims) want += (want.empty() ? "" : ", ") + (e < 0 ? std::string("F") : std::to_string(e));
  M23_CHECK(ok && t.size(0) >= 1, "{}: {}: expected shape ({}) with F >= 1, got {}", op, file.string(), want,
            t.shape());
  const float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i)
    M23_CHECK(std::isfinite(p[i]), "{}: {}: value {} at frame {} is not finite", op, file.string(), p[i],
              i / (t.numel() / t.size(0)));
  return t;
}

std::vector<Caption> load_captions(const fs::path& dir, const std::string& name, const char* op) {
  const fs::path file = dir / "texts" / (name + ".txt");
  return parse_captions(read_text_file(file, op), file.string());
}

}  // namespace

std::vector<Clip3D> read_clips3d(const fs::path& dir, std::string_view split) {
  return read_clips3d(dir, split, ReadOptions{}, nullptr);
}

std::vector<Clip3D> read_clips3d(const fs::path& dir, std::string_view split, const ReadOptions& options,
                                 ReadReport* report) {
  const char* op = "read_clips3d";
  M23_CHECK(fs::is_directory(dir / "new_joints"),
            "{}: {}: no new_joints/ directory (not the HumanML3D layout)", op, dir.string());
  ReadReport r;
  r.has_texts = fs::is_directory(dir / "texts");
  const std::vector<std::string> names = split_names(dir, split, op);
  r.listed = static_cast<int64_t>(names.size());
  std::vector<Clip3D> out;
  for (const auto& name : names) {
    const fs::path jf = dir / "new_joints" / (name + ".npy");
    const fs::path tf = dir / "texts" / (name + ".txt");
    const bool have = fs::is_regular_file(jf) && (!r.has_texts || fs::is_regular_file(tf));
    if (!have) {
      const fs::path& missing = fs::is_regular_file(jf) ? tf : jf;
      M23_CHECK(options.skip_missing, "{}: {}: missing (listed in {}.txt; skip_missing skips such names)", op,
                missing.string(), split);
      note_missing(r, missing);
      continue;
    }
    const Tensor j = load_checked(jf, op, {-1, kSmpl22Joints, 3});
    if (!length_ok(j.size(0), options)) {
      ++r.out_of_range;
      continue;
    }
    Clip3D c;
    c.name = name;
    c.joints = positions_from_tensor(j, jf.string());
    c.fps = 20;
    if (r.has_texts) c.captions = load_captions(dir, name, op);
    out.push_back(std::move(c));
  }
  r.loaded = static_cast<int64_t>(out.size());
  if (report) *report = r;
  return out;
}

// ---- 2D ----

void detail::write_dataset2d_files(const fs::path& tmp, const std::vector<Clip2D>& clips,
                                   const Splits& splits) {
  const char* op = "write_dataset2d";
  std::vector<std::string> names;
  for (const Clip2D& c : clips) {
    check_name(c.name, op);
    const KeypointClip& k = c.keypoints;
    M23_CHECK(
        k.set == clips[0].keypoints.set && k.fps == clips[0].keypoints.fps,
        "{}: clip '{}' is {} at {} fps but clip '{}' is {} at {} fps (one joint set and fps per dataset)", op,
        c.name, keypoint_set_name(k.set), k.fps, clips[0].name, keypoint_set_name(clips[0].keypoints.set),
        clips[0].keypoints.fps);
    M23_CHECK(k.fps > 0 && std::isfinite(k.fps), "{}: clip '{}': fps {} must be > 0", op, c.name, k.fps);
    try {
      (void)to_smpl22(k);  // checks shapes, finite values and confidence in [0, 1]
    } catch (const Error& e) {
      throw Error(fmt::format("{}: clip '{}': {}", op, c.name, e.what()));
    }
    M23_CHECK(k.xy.size(0) >= 1, "{}: clip '{}' has no frames", op, c.name);
    names.push_back(c.name);
  }
  for (const char* sub : {"keypoints2d", "confidence", "texts"}) fs::create_directory(tmp / sub);
  write_splits(tmp, op, names, splits);
  for (const Clip2D& c : clips) {
    write_npy_file(tmp / "keypoints2d" / (c.name + ".npy"), op, c.keypoints.xy);
    write_npy_file(tmp / "confidence" / (c.name + ".npy"), op, c.keypoints.confidence);
    write_texts(tmp, op, c.name, c.captions);
  }
  nlohmann::ordered_json meta;
  meta["format"] = "m23-keypoints2d";
  meta["joint_set"] = keypoint_set_name(clips.empty() ? KeypointSet::Smpl22 : clips[0].keypoints.set);
  meta["fps"] = clips.empty() ? 30.0 : clips[0].keypoints.fps;
  meta["clips"] = clips.size();
  write_text_file(tmp / "meta.json", op, meta.dump(2) + "\n");
}

Meta2D read_meta2d(const fs::path& dir) {
  const fs::path file = dir / "meta.json";
  M23_CHECK(fs::is_regular_file(file), "read_clips2d: {}: missing (not the 2D keypoint layout)",
            file.string());
  return parse_meta2d(read_text_file(file, "read_clips2d"), file.string());
}

Meta2D parse_meta2d(const std::string& text, const std::string& file) {
  const char* op = "read_clips2d";
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: {}: not valid JSON: {}", op, file, e.what()));
  }
  M23_CHECK(j.is_object() && j.contains("joint_set") && j["joint_set"].is_string(),
            "{}: {}: needs a string \"joint_set\"", op, file);
  M23_CHECK(j.contains("fps") && j["fps"].is_number() && j["fps"].get<double>() > 0,
            "{}: {}: needs a number \"fps\" > 0", op, file);
  Meta2D m;
  const std::string set = j["joint_set"].get<std::string>();
  try {
    m.set = keypoint_set(set);
  } catch (const Error& e) {
    throw Error(fmt::format("{}: {}: {}", op, file, e.what()));
  }
  m.fps = j["fps"].get<double>();
  return m;
}

std::vector<Clip2D> read_clips2d(const fs::path& dir, std::string_view split) {
  return read_clips2d(dir, split, ReadOptions{}, nullptr);
}

std::vector<Clip2D> read_clips2d(const fs::path& dir, std::string_view split, const ReadOptions& options,
                                 ReadReport* report) {
  const char* op = "read_clips2d";
  const Meta2D meta = read_meta2d(dir);
  const int64_t J = static_cast<int64_t>(keypoint_joint_names(meta.set).size());
  ReadReport r;
  r.has_texts = fs::is_directory(dir / "texts");
  const std::vector<std::string> names = split_names(dir, split, op);
  r.listed = static_cast<int64_t>(names.size());
  std::vector<Clip2D> out;
  for (const auto& name : names) {
    const fs::path kf = dir / "keypoints2d" / (name + ".npy");
    const fs::path cf = dir / "confidence" / (name + ".npy");
    const fs::path tf = dir / "texts" / (name + ".txt");
    fs::path missing;
    for (const fs::path* f : {&kf, &cf, &tf})
      if (missing.empty() && !fs::is_regular_file(*f) && (f != &tf || r.has_texts)) missing = *f;
    if (!missing.empty()) {
      M23_CHECK(options.skip_missing, "{}: {}: missing (listed in {}.txt; skip_missing skips such names)", op,
                missing.string(), split);
      note_missing(r, missing);
      continue;
    }
    Clip2D c;
    c.name = name;
    c.keypoints.set = meta.set;
    c.keypoints.fps = meta.fps;
    c.keypoints.xy = load_checked(kf, op, {-1, J, 2});
    c.keypoints.confidence = load_checked(cf, op, {c.keypoints.xy.size(0), J});
    const float* p = c.keypoints.confidence.data();
    for (int64_t i = 0; i < c.keypoints.confidence.numel(); ++i)
      M23_CHECK(p[i] >= 0 && p[i] <= 1, "{}: {}: confidence {} at frame {} joint {} is outside [0, 1]", op,
                cf.string(), p[i], i / J, i % J);
    if (!length_ok(c.keypoints.xy.size(0), options)) {
      ++r.out_of_range;
      continue;
    }
    if (r.has_texts) c.captions = load_captions(dir, name, op);
    out.push_back(std::move(c));
  }
  r.loaded = static_cast<int64_t>(out.size());
  if (report) *report = r;
  return out;
}

// ---- sub-clips ----

std::vector<Clip3D> expand_subclips(const std::vector<Clip3D>& clips, const SubclipOptions& o,
                                    SubclipReport* report) {
  SubclipReport r;
  std::vector<Clip3D> out;
  const auto in_range = [&](int64_t f) { return f >= o.min_frames && f < o.max_frames; };
  for (const Clip3D& c : clips) {
    Clip3D whole;
    whole.name = c.name;
    whole.fps = c.fps;
    std::vector<Clip3D> subs;
    for (const Caption& cap : c.captions) {
      if (cap.start == 0 && cap.end == 0) {
        whole.captions.push_back(cap);
        continue;
      }
      // Python's int() of the product, and slice bounds clamped to the clip.
      const int64_t F = c.joints.frames;
      const int64_t a = std::min(F, static_cast<int64_t>(cap.start * c.fps));
      const int64_t b = std::min(F, static_cast<int64_t>(cap.end * c.fps));
      if (!in_range(b - a)) {
        ++r.skipped_length;
        continue;
      }
      Clip3D sub;
      sub.name = fmt::format("{}#{}-{}", c.name, a, b);
      sub.fps = c.fps;
      sub.joints = Positions(b - a, c.joints.joints, Vec3::Zero());
      std::copy(c.joints.frame(a), c.joints.frame(b), sub.joints.data.begin());
      Caption sc = cap;
      sc.start = sc.end = 0;
      sub.captions.push_back(std::move(sc));
      subs.push_back(std::move(sub));
      ++r.subclips;
    }
    const bool keep = !whole.captions.empty() || (c.captions.empty() && o.keep_uncaptioned);
    if (keep) {
      whole.joints = c.joints;
      out.push_back(std::move(whole));
      ++r.whole;
    } else if (!c.captions.empty()) {
      ++r.no_whole_caption;
    }
    for (Clip3D& s : subs) out.push_back(std::move(s));
  }
  if (report) *report = r;
  return out;
}

namespace {

std::string trimmed(std::string_view s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string_view::npos) return {};
  const size_t b = s.find_last_not_of(" \t\r\n");
  return std::string(s.substr(a, b - a + 1));
}

void check_licence(std::string_view licence, const std::string& where) {
  M23_CHECK(!licence.empty(), "{}: the licence is empty", where);
  M23_CHECK(licence.size() <= kMaxLicence, "{}: the licence has {} characters (at most {})", where,
            licence.size(), kMaxLicence);
  M23_CHECK(licence.find('\n') == std::string_view::npos, "{}: the licence must be one line", where);
}

}  // namespace

void write_licence(const fs::path& dir, std::string_view licence) {
  const std::string t = trimmed(licence);
  check_licence(t, (dir / "licence.txt").string());
  const std::string text = t + "\n";
  write_text_atomic(dir / "licence.txt", text, "write_licence");
}

std::string read_licence(const fs::path& dir) {
  const fs::path p = dir / "licence.txt";
  std::error_code ec;
  if (!fs::exists(p, ec)) return {};
  M23_CHECK(fs::file_size(p, ec) <= kMaxLicence + 2 && !ec,
            "{}: larger than a licence line ({} characters at most)", p.string(), kMaxLicence);
  std::ifstream f(p, std::ios::binary);
  M23_CHECK(f.good(), "{}: cannot read it", p.string());
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string t = trimmed(ss.str());
  check_licence(t, p.string());
  return t;
}

}  // namespace m23::data
