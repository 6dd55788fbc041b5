#include "geometry/amc.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <numbers>

#include "geometry/text_lines.h"
#include "tensor/error.h"

namespace m23::geometry {
namespace {

using detail::TextLine;
using detail::TextLines;

std::string lower(std::string_view s) {
  std::string o(s);
  for (char& c : o) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return o;
}

bool dof_from_name(std::string_view s, AcclaimDof& d) {
  static constexpr std::array<std::string_view, 6> kNames = {"tx", "ty", "tz", "rx", "ry", "rz"};
  const std::string l = lower(s);
  for (size_t i = 0; i < kNames.size(); ++i)
    if (l == kNames[i]) {
      d = static_cast<AcclaimDof>(i);
      return true;
    }
  return false;
}

bool valid_order(std::string_view o) {
  return o.size() == 3 && std::is_permutation(o.begin(), o.end(), std::string_view("XYZ").begin());
}

// Rotation of Euler angles applied in `order` (first letter first), column vectors.
Eigen::Matrix3d euler(const std::array<double, 3>& angles, std::string_view order, double to_rad) {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  for (size_t i = 0; i < 3; ++i)
    r = Eigen::AngleAxisd(angles[i] * to_rad, Eigen::Vector3d::Unit(order[i] - 'X')).toRotationMatrix() * r;
  return r;
}

void read_vec3(const TextLines& t, const TextLine& l, size_t first, std::array<double, 3>& v,
               std::string_view what) {
  for (size_t a = 0; a < 3; ++a) v[a] = t.number(l, first + a, what);
}

Asf parse(const TextLines& t) {
  Asf asf;
  const auto& lines = t.lines();
  std::string section;
  bool in_bone = false, in_hierarchy = false, hierarchy_done = false, has_bonedata = false;
  bool hierarchy_begun = false;
  AsfBone bone;
  bool bone_dir = false, bone_len = false;
  std::vector<bool> has_parent;
  int64_t bone_begin = 0;
  for (const TextLine& l : lines) {
    if (l.words.empty() || l.words[0].front() == '#') continue;
    const std::string_view w0 = l.words[0];
    if (w0.front() == ':') {
      if (in_bone) t.fail(l.number, fmt::format("section '{}' inside a bone block (missing 'end')", w0));
      if (in_hierarchy) t.fail(l.number, fmt::format("section '{}' inside :hierarchy (missing 'end')", w0));
      section = w0;
      // One :bonedata, then one :hierarchy (which names the bones): a bone added after the
      // hierarchy, or a second hierarchy, would have no parent recorded.
      if (section == ":bonedata" && (has_bonedata || hierarchy_begun))
        t.fail(l.number, has_bonedata ? "a second ':bonedata' section" : "':bonedata' after ':hierarchy'");
      if (section == ":hierarchy" && hierarchy_begun) t.fail(l.number, "a second ':hierarchy' section");
      if (section == ":bonedata") has_bonedata = true;
      static constexpr std::array<std::string_view, 8> kSections = {
          ":version", ":name", ":units", ":documentation", ":root", ":bonedata", ":hierarchy", ":skin"};
      if (std::find(kSections.begin(), kSections.end(), section) == kSections.end())
        t.fail(l.number, fmt::format("unknown section '{}'", section));
      continue;
    }
    if (section == ":units") {
      if (w0 == "length") {
        asf.length_unit = t.number(l, 1, "length unit");
        if (!(asf.length_unit > 0)) t.fail(l.number, "length unit must be > 0");
      } else if (w0 == "angle") {
        const std::string u = l.words.size() > 1 ? lower(l.words[1]) : "";
        if (u != "deg" && u != "rad")
          t.fail(l.number, fmt::format("angle unit must be deg or rad, found '{}'", u));
        asf.degrees = u == "deg";
      } else if (w0 != "mass") {
        t.fail(l.number, fmt::format("unknown keyword '{}' in :units", w0));
      }
    } else if (section == ":root") {
      if (w0 == "order") {
        asf.root_order.clear();
        for (size_t i = 1; i < l.words.size(); ++i) {
          AcclaimDof d{};
          if (!dof_from_name(l.words[i], d))
            t.fail(l.number, fmt::format("unknown root channel '{}'", l.words[i]));
          if (std::find(asf.root_order.begin(), asf.root_order.end(), d) != asf.root_order.end())
            t.fail(l.number, fmt::format("root channel '{}' twice", l.words[i]));
          asf.root_order.push_back(d);
        }
        if (asf.root_order.size() != 6)
          t.fail(l.number, "root order must list TX TY TZ RX RY RZ (6 channels)");
      } else if (w0 == "axis") {
        if (l.words.size() != 2 || !valid_order(l.words[1]))
          t.fail(l.number, "root axis must be an order like XYZ");
        asf.root_axis = l.words[1];
      } else if (w0 == "position") {
        read_vec3(t, l, 1, asf.root_position, "root position");
      } else if (w0 == "orientation") {
        read_vec3(t, l, 1, asf.root_orientation, "root orientation");
      } else {
        t.fail(l.number, fmt::format("unknown keyword '{}' in :root", w0));
      }
    } else if (section == ":bonedata") {
      if (!in_bone) {
        if (w0 != "begin") t.fail(l.number, fmt::format("expected 'begin' of a bone, found '{}'", w0));
        in_bone = true;
        bone = AsfBone{};
        bone_dir = bone_len = false;
        bone_begin = l.number;
      } else if (w0 == "end") {
        if (bone.name.empty()) t.fail(l.number, "bone without a name");
        if (!bone_dir || !bone_len)
          t.fail(l.number, fmt::format("bone '{}' lacks direction or length", bone.name));
        if (asf.find(bone.name) >= 0 || bone.name == "root")
          t.fail(bone_begin, fmt::format("duplicate bone name '{}'", bone.name));
        asf.bones.push_back(bone);
        in_bone = false;
      } else if (w0 == "id" || w0 == "bodymass" || w0 == "cofmass" || w0 == "limits" || w0.front() == '(') {
        // not needed for kinematics (limits may continue over several "(a b)" lines)
      } else if (w0 == "name") {
        if (l.words.size() != 2) t.fail(l.number, "bone name must be one word");
        bone.name = l.words[1];
      } else if (w0 == "direction") {
        read_vec3(t, l, 1, bone.direction, "bone direction");
        bone_dir = true;
      } else if (w0 == "length") {
        bone.length = t.number(l, 1, "bone length");
        if (bone.length < 0) t.fail(l.number, "bone length must be >= 0");
        bone_len = true;
      } else if (w0 == "axis") {
        read_vec3(t, l, 1, bone.axis, "bone axis angle");
        if (l.words.size() != 5 || !valid_order(l.words[4]))
          t.fail(l.number, "bone axis needs 3 angles and an order like XYZ");
        bone.axis_order = l.words[4];
      } else if (w0 == "dof") {
        for (size_t i = 1; i < l.words.size(); ++i) {
          AcclaimDof d{};
          if (!dof_from_name(l.words[i], d) || d < AcclaimDof::RX)
            t.fail(l.number, fmt::format("unsupported dof '{}' (bones take rx, ry, rz)", l.words[i]));
          if (std::find(bone.dofs.begin(), bone.dofs.end(), d) != bone.dofs.end())
            t.fail(l.number, fmt::format("dof '{}' twice", l.words[i]));
          bone.dofs.push_back(d);
        }
      } else {
        t.fail(l.number, fmt::format("unknown keyword '{}' in bone data", w0));
      }
    } else if (section == ":hierarchy") {
      if (!in_hierarchy) {
        if (w0 != "begin") t.fail(l.number, fmt::format("expected 'begin' of the hierarchy, found '{}'", w0));
        if (hierarchy_begun) t.fail(l.number, "a second hierarchy block");
        hierarchy_begun = true;
        in_hierarchy = true;
        has_parent.assign(asf.bones.size(), false);
      } else if (w0 == "end") {
        in_hierarchy = false;
        hierarchy_done = true;
      } else {
        const int p = w0 == "root" ? -1 : asf.find(w0);
        if (p < 0 && w0 != "root") t.fail(l.number, fmt::format("unknown bone '{}' in the hierarchy", w0));
        for (size_t i = 1; i < l.words.size(); ++i) {
          const int c = asf.find(l.words[i]);
          if (c < 0) t.fail(l.number, fmt::format("unknown bone '{}' in the hierarchy", l.words[i]));
          if (has_parent[static_cast<size_t>(c)])
            t.fail(l.number, fmt::format("bone '{}' has two parents", l.words[i]));
          has_parent[static_cast<size_t>(c)] = true;
          asf.bones[static_cast<size_t>(c)].parent = p;
        }
      }
    }
    // :version, :name, :documentation, :skin: free text, ignored.
  }
  const int64_t last = lines.empty() ? 1 : lines.back().number;
  if (in_bone) t.fail(last, "truncated: bone block without 'end'");
  if (in_hierarchy) t.fail(last, "truncated: :hierarchy without 'end'");
  if (!has_bonedata || !hierarchy_done) t.fail(last, "truncated: no :bonedata or :hierarchy section");
  if (asf.root_order.empty())
    asf.root_order = {AcclaimDof::TX, AcclaimDof::TY, AcclaimDof::TZ,
                      AcclaimDof::RX, AcclaimDof::RY, AcclaimDof::RZ};
  for (size_t b = 0; b < asf.bones.size(); ++b) {
    if (!has_parent[b]) t.fail(last, fmt::format("bone '{}' is not in the hierarchy", asf.bones[b].name));
    // A cycle would never reach the root.
    int p = asf.bones[b].parent;
    for (size_t steps = 0; p >= 0; ++steps) {
      if (steps > asf.bones.size())
        t.fail(last, fmt::format("bone '{}' is in a cycle of the hierarchy", asf.bones[b].name));
      p = asf.bones[static_cast<size_t>(p)].parent;
    }
  }
  return asf;
}

Amc parse_motion(const TextLines& t, const Asf& asf) {
  Amc amc;
  const size_t nb = asf.bones.size();
  std::vector<char> seen;
  int64_t frame_line = 0, expected_number = 0;
  const auto finish = [&](int64_t at) {
    if (amc.values.empty()) return;
    if (!seen[0])
      t.fail(at, fmt::format("frame {} (line {}) has no root line", expected_number - 1, frame_line));
    for (size_t b = 0; b < nb; ++b)
      if (!seen[b + 1] && !asf.bones[b].dofs.empty())
        t.fail(at, fmt::format("frame {} (line {}) has no line for bone '{}'", expected_number - 1,
                               frame_line, asf.bones[b].name));
  };
  bool radians = false;
  for (const TextLine& l : t.lines()) {
    if (l.words.empty() || l.words[0].front() == '#') continue;
    const std::string_view w0 = l.words[0];
    if (w0.front() == ':') {
      if (!amc.values.empty()) t.fail(l.number, fmt::format("header keyword '{}' after the first frame", w0));
      if (w0 == ":RADIANS")
        radians = true;
      else if (w0 == ":DEGREES")
        radians = false;
      else if (w0 != ":FULLY-SPECIFIED")
        t.fail(l.number, fmt::format("unknown keyword '{}'", w0));
      continue;
    }
    if (l.words.size() == 1 && std::isdigit(static_cast<unsigned char>(w0.front()))) {
      const int64_t n = t.integer(l, 0, "frame number");
      finish(l.number);
      if (!amc.values.empty() && n != expected_number)
        t.fail(l.number, fmt::format("frame number {} after frame {} (frames must be consecutive)", n,
                                     expected_number - 1));
      expected_number = n + 1;
      frame_line = l.number;
      amc.values.emplace_back(nb + 1);
      seen.assign(nb + 1, 0);
      continue;
    }
    if (amc.values.empty()) t.fail(l.number, fmt::format("bone line '{}' before the first frame number", w0));
    const int b = w0 == "root" ? -1 : asf.find(w0);
    if (b < 0 && w0 != "root") t.fail(l.number, fmt::format("unknown bone '{}' (not in the ASF)", w0));
    const size_t slot = static_cast<size_t>(b + 1);
    if (seen[slot]) t.fail(l.number, fmt::format("bone '{}' twice in frame {}", w0, expected_number - 1));
    seen[slot] = 1;
    const size_t want = b < 0 ? asf.root_order.size() : asf.bones[static_cast<size_t>(b)].dofs.size();
    if (l.words.size() - 1 != want)
      t.fail(l.number,
             fmt::format("bone '{}' has {} values, the ASF gives it {}", w0, l.words.size() - 1, want));
    auto& v = amc.values.back()[slot];
    for (size_t i = 1; i < l.words.size(); ++i) {
      double x = t.number(l, i, fmt::format("value {} of bone '{}'", i, w0));
      // Translations are lengths; only angles convert.
      const bool angle = b >= 0 || asf.root_order[i - 1] >= AcclaimDof::RX;
      if (radians && angle) x *= 180.0 / std::numbers::pi;
      v.push_back(x);
    }
  }
  finish(t.lines().empty() ? 1 : t.lines().back().number);
  amc.num_frames = static_cast<int64_t>(amc.values.size());
  return amc;
}

}  // namespace

int Asf::find(std::string_view name) const {
  for (size_t i = 0; i < bones.size(); ++i)
    if (bones[i].name == name) return static_cast<int>(i);
  return -1;
}

Asf read_asf(const std::filesystem::path& path) { return parse(TextLines::from_file(path, "read_asf")); }
Asf parse_asf(std::string text, std::string source) {
  return parse(TextLines(std::move(text), "read_asf", std::move(source)));
}
Amc read_amc(const std::filesystem::path& path, const Asf& asf) {
  return parse_motion(TextLines::from_file(path, "read_amc"), asf);
}
Amc parse_amc(std::string text, const Asf& asf, std::string source) {
  return parse_motion(TextLines(std::move(text), "read_amc", std::move(source)), asf);
}

std::vector<std::string> amc_joint_names(const Asf& asf) {
  std::vector<std::string> out{"root"};
  for (const auto& b : asf.bones) out.push_back(b.name);
  return out;
}

Tensor amc_world_positions(const Asf& asf, const Amc& amc) {
  const size_t nb = asf.bones.size();
  const double to_rad = asf.degrees ? std::numbers::pi / 180.0 : 1.0;
  constexpr double kDeg = std::numbers::pi / 180.0;  // AMC values are kept in degrees
  // Bones in an order where parents come first.
  std::vector<int> order;
  std::vector<char> placed(nb, 0);
  while (order.size() < nb) {
    const size_t before = order.size();
    for (size_t b = 0; b < nb; ++b)
      if (!placed[b] && (asf.bones[b].parent < 0 || placed[static_cast<size_t>(asf.bones[b].parent)])) {
        placed[b] = 1;
        order.push_back(static_cast<int>(b));
      }
    M23_CHECK(order.size() > before, "amc_world_positions: the ASF hierarchy has a cycle");
  }
  std::vector<Eigen::Matrix3d> C(nb), Cinv(nb);
  for (size_t b = 0; b < nb; ++b) {
    C[b] = euler(asf.bones[b].axis, asf.bones[b].axis_order, to_rad);
    Cinv[b] = C[b].transpose();
  }
  const Eigen::Matrix3d Croot = euler(asf.root_orientation, asf.root_axis, to_rad);
  const double scale = asf.metres_per_unit();
  const int64_t F = amc.num_frames;
  Tensor out = Tensor::empty({F, static_cast<int64_t>(nb + 1), 3});
  float* o = out.data();
  std::vector<Eigen::Matrix3d> R(nb);
  std::vector<Eigen::Vector3d> end(nb);
  for (int64_t f = 0; f < F; ++f) {
    const auto& fv = amc.values[static_cast<size_t>(f)];
    M23_CHECK(fv.size() == nb + 1 && fv[0].size() == asf.root_order.size(),
              "amc_world_positions: frame {} does not fit the ASF", f);
    Eigen::Vector3d root(asf.root_position[0], asf.root_position[1], asf.root_position[2]);
    Eigen::Matrix3d M = Eigen::Matrix3d::Identity();
    for (size_t i = 0; i < asf.root_order.size(); ++i) {
      const int d = static_cast<int>(asf.root_order[i]);
      if (d < 3)
        root[d] += fv[0][i];
      else
        M = Eigen::AngleAxisd(fv[0][i] * kDeg, Eigen::Vector3d::Unit(d - 3)).toRotationMatrix() * M;
    }
    const Eigen::Matrix3d Rroot = Croot * M * Croot.transpose();
    for (int bi : order) {
      const size_t b = static_cast<size_t>(bi);
      const AsfBone& bone = asf.bones[b];
      M23_CHECK(fv[b + 1].size() == bone.dofs.size(), "amc_world_positions: frame {} bone '{}' has {} values",
                f, bone.name, fv[b + 1].size());
      Eigen::Matrix3d Mb = Eigen::Matrix3d::Identity();
      for (size_t i = 0; i < bone.dofs.size(); ++i)
        Mb = Eigen::AngleAxisd(fv[b + 1][i] * kDeg, Eigen::Vector3d::Unit(static_cast<int>(bone.dofs[i]) - 3))
                 .toRotationMatrix() *
             Mb;
      const bool at_root = bone.parent < 0;
      const Eigen::Matrix3d& Rp = at_root ? Rroot : R[static_cast<size_t>(bone.parent)];
      const Eigen::Vector3d& start = at_root ? root : end[static_cast<size_t>(bone.parent)];
      R[b] = Rp * C[b] * Mb * Cinv[b];
      end[b] = start + R[b] * (Eigen::Vector3d(bone.direction[0], bone.direction[1], bone.direction[2]) *
                               bone.length);
    }
    for (int a = 0; a < 3; ++a) *o++ = static_cast<float>(root[a] * scale);
    for (size_t b = 0; b < nb; ++b)
      for (int a = 0; a < 3; ++a) *o++ = static_cast<float>(end[b][a] * scale);
  }
  return out;
}

}  // namespace m23::geometry
