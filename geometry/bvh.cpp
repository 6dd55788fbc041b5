#include "geometry/bvh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "geometry/text_lines.h"
#include "tensor/error.h"
#include "tensor/io_common.h"

namespace m23::geometry {
namespace {

using detail::TextLine;
using detail::TextLines;

// Walks the words of a TextLines in order, across lines, remembering where each came from.
class Cursor {
 public:
  explicit Cursor(const TextLines& t) : t_(t) { skip(); }
  bool done() const { return li_ >= t_.lines().size(); }
  int64_t line() const { return done() ? last_line() : t_.lines()[li_].number; }
  size_t line_index() const { return li_; }
  std::string_view peek() const { return done() ? std::string_view() : t_.lines()[li_].words[wi_]; }
  std::string_view next(std::string_view expected) {
    if (done()) t_.fail(last_line(), fmt::format("unexpected end of file, expected {}", expected));
    const std::string_view w = t_.lines()[li_].words[wi_];
    ++wi_;
    skip();
    return w;
  }
  // The words left on the current word's line (consumed).
  std::vector<std::string_view> rest_of_line() {
    std::vector<std::string_view> out;
    if (done()) return out;
    const auto& words = t_.lines()[li_].words;
    out.assign(words.begin() + static_cast<std::ptrdiff_t>(wi_), words.end());
    wi_ = words.size();
    skip();
    return out;
  }
  void expect(std::string_view keyword) {
    const int64_t at = line();
    const std::string_view w = next(fmt::format("'{}'", keyword));
    if (w != keyword) t_.fail(at, fmt::format("expected '{}', found '{}'", keyword, w));
  }
  double number(std::string_view what) {
    const int64_t at = line();
    const std::string_view w = next(what);
    double v = 0;
    if (!detail::parse_double(w, v)) t_.fail(at, fmt::format("{} is not a finite number: '{}'", what, w));
    return v;
  }
  // True if the next word is on a line after `line_number` (or there is none).
  bool at_new_line(int64_t line_number) const { return done() || line() != line_number; }

 private:
  void skip() {
    while (li_ < t_.lines().size() && wi_ >= t_.lines()[li_].words.size()) {
      ++li_;
      wi_ = 0;
    }
  }
  int64_t last_line() const { return t_.lines().empty() ? 1 : t_.lines().back().number; }
  const TextLines& t_;
  size_t li_ = 0, wi_ = 0;
};

bool channel_from_name(std::string_view s, BvhChannel& c) {
  static constexpr std::array<std::string_view, 6> kNames = {"Xposition", "Yposition", "Zposition",
                                                             "Xrotation", "Yrotation", "Zrotation"};
  for (size_t i = 0; i < kNames.size(); ++i)
    if (s == kNames[i]) {
      c = static_cast<BvhChannel>(i);
      return true;
    }
  return false;
}

class HierarchyParser {
 public:
  HierarchyParser(const TextLines& t, Cursor& c, Bvh& b) : t_(t), c_(c), b_(b) {}

  // After "ROOT" / "JOINT" / "End" has been consumed at line `at`; `depth` joints enclose it. The
  // recursion is bounded (kMaxBvhDepth), so a hostile file cannot overflow the stack.
  void joint(int parent, bool end_site, int64_t at, int depth) {
    if (depth >= kMaxBvhDepth)
      t_.fail(at,
              fmt::format("the hierarchy nests deeper than {} joints (a body has far fewer)", kMaxBvhDepth));
    BvhJoint j;
    j.parent = parent;
    j.end_site = end_site;
    if (end_site) {
      c_.expect("Site");
      const std::string base = b_.joints[static_cast<size_t>(parent)].name + "_End";
      j.name = base;
      for (int k = 2; b_.find(j.name) >= 0; ++k) j.name = base + std::to_string(k);
    } else {
      if (c_.at_new_line(at)) t_.fail(at, "missing joint name");
      const auto words = c_.rest_of_line();
      for (size_t i = 0; i < words.size(); ++i) {
        if (i) j.name += ' ';
        j.name.append(words[i]);
      }
      if (j.name == "{") t_.fail(at, "missing joint name");
      if (b_.find(j.name) >= 0) t_.fail(at, fmt::format("duplicate joint name '{}'", j.name));
    }
    c_.expect("{");
    const int index = static_cast<int>(b_.joints.size());
    b_.joints.push_back(j);
    bool has_offset = false, has_channels = false;
    for (;;) {
      const int64_t kw_line = c_.line();
      const std::string_view kw = c_.next("'}'");
      BvhJoint& me = b_.joints[static_cast<size_t>(index)];
      if (kw == "}") break;
      if (kw == "OFFSET") {
        if (has_offset) t_.fail(kw_line, fmt::format("second OFFSET in joint '{}'", me.name));
        for (int a = 0; a < 3; ++a) {
          const double v = c_.number("OFFSET value");
          if (std::abs(v) > kMaxBvhValue)
            t_.fail(kw_line,
                    fmt::format("OFFSET value {} of joint '{}' is beyond ±{:g}", v, me.name, kMaxBvhValue));
          me.offset[static_cast<size_t>(a)] = v;
        }
        has_offset = true;
      } else if (kw == "CHANNELS" && !end_site) {
        if (has_channels) t_.fail(kw_line, fmt::format("second CHANNELS in joint '{}'", me.name));
        const double n = c_.number("channel count");
        if (n != std::floor(n) || n < 0 || n > 6)
          t_.fail(kw_line, fmt::format("channel count must be 0..6, found {}", n));
        for (int k = 0; k < static_cast<int>(n); ++k) {
          const int64_t at_ch = c_.line();
          const std::string_view name = c_.next("channel name");
          BvhChannel ch{};
          if (!channel_from_name(name, ch))
            t_.fail(at_ch, fmt::format("unknown channel '{}' in joint '{}' (CHANNELS {} expects {} names)",
                                       name, me.name, static_cast<int>(n), static_cast<int>(n)));
          for (BvhChannel prev : me.channels)
            if (prev == ch) t_.fail(at_ch, fmt::format("channel '{}' twice in joint '{}'", name, me.name));
          me.channels.push_back(ch);
        }
        me.first_channel = b_.num_channels;
        b_.num_channels += static_cast<int>(n);
        has_channels = true;
      } else if ((kw == "JOINT" || kw == "End") && !end_site) {
        if (!has_offset || !has_channels)
          t_.fail(kw_line, fmt::format("joint '{}' needs OFFSET and CHANNELS before its children", me.name));
        joint(index, kw == "End", kw_line, depth + 1);
      } else {
        t_.fail(kw_line,
                fmt::format("unknown keyword '{}' in {} '{}'", kw, end_site ? "End Site of" : "joint",
                            end_site ? b_.joints[static_cast<size_t>(parent)].name : me.name));
      }
    }
    const BvhJoint& me = b_.joints[static_cast<size_t>(index)];
    if (!has_offset) t_.fail(c_.line(), fmt::format("'{}' has no OFFSET", me.name));
    if (!end_site && !has_channels) t_.fail(c_.line(), fmt::format("joint '{}' has no CHANNELS", me.name));
  }

 private:
  const TextLines& t_;
  Cursor& c_;
  Bvh& b_;
};

Bvh parse(const TextLines& t) {
  Bvh b;
  Cursor c(t);
  c.expect("HIERARCHY");
  for (;;) {
    const int64_t at = c.line();
    const std::string_view kw = c.next("ROOT or MOTION");
    if (kw == "ROOT") {
      HierarchyParser(t, c, b).joint(-1, false, at, 0);
    } else if (kw == "MOTION") {
      break;
    } else {
      t.fail(at, fmt::format("unknown keyword '{}' (expected ROOT or MOTION)", kw));
    }
  }
  if (b.joints.empty()) t.fail(c.line(), "no ROOT joint before MOTION");
  c.expect("Frames:");
  const int64_t frames_line = c.line();
  const double frames = c.number("frame count");
  if (frames != std::floor(frames) || frames < 0 || frames > 1e9)
    t.fail(frames_line, fmt::format("frame count must be a whole number >= 0, found {}", frames));
  b.num_frames = static_cast<int64_t>(frames);
  c.expect("Frame");
  c.expect("Time:");
  const int64_t time_line = c.line();
  b.frame_time = c.number("frame time");
  if (!(b.frame_time > 0)) t.fail(time_line, fmt::format("frame time must be > 0, found {}", b.frame_time));
  if (!c.at_new_line(time_line)) t.fail(time_line, "unexpected values after the frame time");

  // Frame lines: every non-empty line after "Frame Time:" is one frame.
  const auto& lines = t.lines();
  size_t li = 0;
  while (li < lines.size() && lines[li].number <= time_line) ++li;
  // Reserved for the frames the file can hold, not for what its header claims.
  b.motion.reserve(std::min(static_cast<size_t>(b.num_frames), lines.size() - std::min(li, lines.size())) *
                   static_cast<size_t>(b.num_channels));
  int64_t count = 0;
  for (; li < lines.size(); ++li) {
    const TextLine& line = lines[li];
    if (line.words.empty()) continue;
    if (count == b.num_frames)
      t.fail(line.number, fmt::format("more frame lines than 'Frames: {}' declares", b.num_frames));
    if (line.words.size() != static_cast<size_t>(b.num_channels))
      t.fail(line.number, fmt::format("frame {} has {} values, the hierarchy has {} channels", count,
                                      line.words.size(), b.num_channels));
    for (size_t k = 0; k < line.words.size(); ++k) {
      double v = 0;
      if (!detail::parse_double(line.words[k], v))
        t.fail(line.number,
               fmt::format("frame {} value {} is not a finite number: '{}'", count, k, line.words[k]));
      if (std::abs(v) > kMaxBvhValue)
        t.fail(line.number, fmt::format("frame {} value {} is {}, beyond ±{:g} (no position or angle is)",
                                        count, k, line.words[k], kMaxBvhValue));
      b.motion.push_back(v);
    }
    ++count;
  }
  if (count < b.num_frames)
    t.fail(lines.empty() ? 1 : lines.back().number,
           fmt::format("truncated: 'Frames: {}' but {} frame lines", b.num_frames, count));
  return b;
}

void check_bvh(const Bvh& b, const char* op) {
  M23_CHECK(!b.joints.empty(), "{}: no joints", op);
  int columns = 0;
  for (size_t i = 0; i < b.joints.size(); ++i) {
    const BvhJoint& j = b.joints[i];
    M23_CHECK(j.parent < static_cast<int>(i), "{}: joint {} '{}' comes before its parent {}", op, i, j.name,
              j.parent);
    M23_CHECK(j.parent >= 0 || !j.end_site, "{}: End Site {} has no parent", op, i);
    M23_CHECK(j.parent < 0 || !b.joints[static_cast<size_t>(j.parent)].end_site,
              "{}: joint '{}' has an End Site as parent", op, j.name);
    M23_CHECK(!j.end_site || j.channels.empty(), "{}: End Site '{}' has channels", op, j.name);
    M23_CHECK(j.channels.size() <= 6, "{}: joint '{}' has {} channels", op, j.name, j.channels.size());
    M23_CHECK(j.channels.empty() || j.first_channel == columns,
              "{}: joint '{}' first_channel {}, expected {} (channels in joint order)", op, j.name,
              j.first_channel, columns);
    columns += static_cast<int>(j.channels.size());
  }
  M23_CHECK(columns == b.num_channels, "{}: joints have {} channels, num_channels is {}", op, columns,
            b.num_channels);
  M23_CHECK(b.num_frames >= 0 &&
                b.motion.size() == static_cast<size_t>(b.num_frames) * static_cast<size_t>(columns),
            "{}: motion has {} values, expected {} frames x {} channels", op, b.motion.size(), b.num_frames,
            columns);
  M23_CHECK(b.frame_time > 0 && std::isfinite(b.frame_time), "{}: frame time {} must be > 0", op,
            b.frame_time);
}

}  // namespace

const char* bvh_channel_name(BvhChannel c) {
  static constexpr const char* kNames[] = {"Xposition", "Yposition", "Zposition",
                                           "Xrotation", "Yrotation", "Zrotation"};
  return kNames[static_cast<int>(c)];
}

int Bvh::find(std::string_view name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

std::vector<std::string> Bvh::joint_names() const {
  std::vector<std::string> out;
  for (const auto& j : joints) out.push_back(j.name);
  return out;
}

Bvh read_bvh(const std::filesystem::path& path) { return parse(TextLines::from_file(path, "read_bvh")); }

Bvh parse_bvh(std::string text, std::string source) {
  return parse(TextLines(std::move(text), "read_bvh", std::move(source)));
}

std::string format_bvh(const Bvh& b) {
  check_bvh(b, "format_bvh");
  std::vector<std::vector<int>> children(b.joints.size());
  for (size_t i = 0; i < b.joints.size(); ++i)
    if (b.joints[i].parent >= 0)
      children[static_cast<size_t>(b.joints[i].parent)].push_back(static_cast<int>(i));
  // Joints are written depth first, so their channel columns must follow that order too.
  std::vector<int> order;
  std::string out = "HIERARCHY\n";
  const auto write = [&](const auto& self, int index, int depth) -> void {
    const BvhJoint& j = b.joints[static_cast<size_t>(index)];
    const std::string pad(static_cast<size_t>(2 * depth), ' ');
    if (j.end_site)
      out += pad + "End Site\n";
    else
      out += pad + (j.parent < 0 ? "ROOT " : "JOINT ") + j.name + "\n";
    out += pad + "{\n";
    out += fmt::format("{}  OFFSET {:.9g} {:.9g} {:.9g}\n", pad, j.offset[0], j.offset[1], j.offset[2]);
    if (!j.end_site) {
      out += fmt::format("{}  CHANNELS {}", pad, j.channels.size());
      for (BvhChannel c : j.channels) out += std::string(" ") + bvh_channel_name(c);
      out += "\n";
      order.push_back(index);
    }
    for (int c : children[static_cast<size_t>(index)]) self(self, c, depth + 1);
    out += pad + "}\n";
  };
  for (size_t i = 0; i < b.joints.size(); ++i)
    if (b.joints[i].parent < 0) write(write, static_cast<int>(i), 0);
  out += fmt::format("MOTION\nFrames: {}\nFrame Time: {:.9g}\n", b.num_frames, b.frame_time);
  for (int64_t f = 0; f < b.num_frames; ++f) {
    const double* row = b.motion.data() + f * b.num_channels;
    bool first = true;
    for (int index : order) {
      const BvhJoint& j = b.joints[static_cast<size_t>(index)];
      for (size_t k = 0; k < j.channels.size(); ++k) {
        const double v = row[j.first_channel + static_cast<int>(k)];
        M23_CHECK(std::isfinite(v), "format_bvh: frame {} joint '{}' channel {} is not finite", f, j.name,
                  bvh_channel_name(j.channels[k]));
        out += fmt::format("{}{:.9g}", first ? "" : " ", v);
        first = false;
      }
    }
    out += "\n";
  }
  return out;
}

void write_bvh(const std::filesystem::path& path, const Bvh& bvh) {
  const std::string text = format_bvh(bvh);
  io_detail::write_file_atomic(path, "write_bvh",
                               [&](io_detail::FileSink& sink) { sink.write(text.data(), text.size()); });
}

Tensor bvh_world_positions(const Bvh& b) {
  check_bvh(b, "bvh_world_positions");
  const int64_t F = b.num_frames;
  const int64_t J = static_cast<int64_t>(b.joints.size());
  Tensor out = Tensor::empty({F, J, 3});
  float* o = out.data();
  std::vector<Eigen::Matrix3d> rot(static_cast<size_t>(J));
  std::vector<Eigen::Vector3d> pos(static_cast<size_t>(J));
  constexpr double kDeg = std::numbers::pi / 180.0;
  for (int64_t f = 0; f < F; ++f) {
    const double* row = b.motion.data() + f * b.num_channels;
    for (int64_t ji = 0; ji < J; ++ji) {
      const BvhJoint& j = b.joints[static_cast<size_t>(ji)];
      Eigen::Vector3d t(j.offset[0], j.offset[1], j.offset[2]);
      Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
      for (size_t k = 0; k < j.channels.size(); ++k) {
        const double v = row[j.first_channel + static_cast<int>(k)];
        const int c = static_cast<int>(j.channels[k]);
        if (c < 3) {
          t[c] = v;  // position channels replace the OFFSET component
        } else {
          // Listed order, column vectors: R = R_first · R_second · R_third.
          r = r * Eigen::AngleAxisd(v * kDeg, Eigen::Vector3d::Unit(c - 3)).toRotationMatrix();
        }
      }
      const size_t s = static_cast<size_t>(ji);
      if (j.parent < 0) {
        rot[s] = r;
        pos[s] = t;
      } else {
        const size_t p = static_cast<size_t>(j.parent);
        pos[s] = pos[p] + rot[p] * t;
        rot[s] = rot[p] * r;
      }
      for (int a = 0; a < 3; ++a) *o++ = static_cast<float>(pos[s][a]);
    }
  }
  return out;
}

}  // namespace m23::geometry
