#include "geometry/retarget.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/frame_array.h"
#include "geometry/humanml3d.h"
#include "geometry/kinematics.h"
#include "geometry/skeleton.h"
#include "tensor/error.h"

namespace m23::geometry {
namespace {

using Sources = std::vector<JointSource>;
Sources one(const char* j) { return {{j, 1.0}}; }
Sources mix(const char* a, double wa, const char* b) { return {{a, wa}, {b, 1.0 - wa}}; }

// Bandai-Namco: joint origins. Spine (+16 cm above Hips), Chest (+25), Neck (+41), Head (+48) cover
// SMPL's spine1 (~+11), spine2 (~+24), spine3 (~+30), neck (~+50), head; Toes_* is the ball of the
// foot, SMPL's *_foot.
JointMap make_bandai() {
  JointMap m{"bandai", 0.01, {}};
  m.smpl = {
      one("Hips"),       one("UpperLeg_L"), one("UpperLeg_R"), one("Spine"),      one("LowerLeg_L"),
      one("LowerLeg_R"), one("Chest"),      one("Foot_L"),     one("Foot_R"),     mix("Chest", 0.6, "Neck"),
      one("Toes_L"),     one("Toes_R"),     one("Neck"),       one("Shoulder_L"), one("Shoulder_R"),
      one("Head"),       one("UpperArm_L"), one("UpperArm_R"), one("LowerArm_L"), one("LowerArm_R"),
      one("Hand_L"),     one("Hand_R")};
  return m;
}

// Acclaim (CMU, HDM05): a bone's position is its END (geometry/amc.h), "root" the pelvis.
// lhipjoint ends at the hip, lfemur at the knee, ltibia at the ankle, lfoot at the ball of the
// foot; lowerback/upperback/thorax end ~11/22/34 cm above the root; lclavicle ends at the
// shoulder, so the collar is halfway along it; the head joint is between the neck's and the
// head's ends.
JointMap make_cmu() {
  JointMap m{"cmu", 1.0, {}};
  m.smpl = {one("root"),
            one("lhipjoint"),
            one("rhipjoint"),
            one("lowerback"),
            one("lfemur"),
            one("rfemur"),
            one("upperback"),
            one("ltibia"),
            one("rtibia"),
            one("thorax"),
            one("lfoot"),
            one("rfoot"),
            one("lowerneck"),
            mix("thorax", 0.5, "lclavicle"),
            mix("thorax", 0.5, "rclavicle"),
            mix("upperneck", 0.5, "head"),
            one("lclavicle"),
            one("rclavicle"),
            one("lhumerus"),
            one("rhumerus"),
            one("lradius"),
            one("rradius")};
  return m;
}

JointMap make_smpl22() {
  JointMap m{"smpl22", 1.0, {}};
  for (size_t j = 0; j < 22; ++j) m.smpl[j] = {{smpl22().names[j], 1.0}};
  return m;
}

const std::vector<JointMap>& builtin() {
  static const std::vector<JointMap> maps = [] {
    std::vector<JointMap> v{make_bandai(), make_cmu(), make_smpl22()};
    JointMap hdm = v[1];
    hdm.name = "hdm05";
    v.push_back(hdm);
    return v;
  }();
  return maps;
}

int find_name(const std::vector<std::string>& names, const std::string& n) {
  const auto it = std::find(names.begin(), names.end(), n);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}

}  // namespace

const JointMap& joint_map(std::string_view name) {
  for (const JointMap& m : builtin())
    if (m.name == name) return m;
  throw Error(
      fmt::format("joint_map: unknown joint map '{}' (known: {})", name, fmt::join(joint_map_names(), ", ")));
}

std::vector<std::string> joint_map_names() {
  std::vector<std::string> out;
  for (const JointMap& m : builtin()) out.push_back(m.name);
  return out;
}

const JointMap& detect_joint_map(const std::vector<std::string>& names, std::string_view source) {
  for (const JointMap& m : builtin()) {
    bool all = true;
    for (const auto& sources : m.smpl)
      for (const JointSource& s : sources) all = all && find_name(names, s.joint) >= 0;
    if (all) return m;
  }
  throw Error(fmt::format("detect_joint_map: {}: no joint map ({}) fits the joints {}", source,
                          fmt::join(joint_map_names(), ", "), fmt::join(names, ", ")));
}

Tensor map_to_smpl22(const Tensor& positions, const std::vector<std::string>& names, const JointMap& map,
                     double metres_per_unit, std::string_view source) {
  M23_CHECK(positions.ndim() == 3 && positions.size(2) == 3,
            "map_to_smpl22: {}: positions must be (F, J, 3), got {}", source, positions.shape());
  M23_CHECK(positions.size(1) == static_cast<int64_t>(names.size()),
            "map_to_smpl22: {}: {} joint names for positions {}", source, names.size(), positions.shape());
  M23_CHECK(std::isfinite(metres_per_unit) && metres_per_unit > 0, "map_to_smpl22: scale {} must be > 0",
            metres_per_unit);
  std::array<std::vector<std::pair<int, double>>, 22> idx;
  for (size_t j = 0; j < 22; ++j) {
    M23_CHECK(!map.smpl[j].empty(), "map_to_smpl22: joint map '{}' gives no source for SMPL joint '{}'",
              map.name, smpl22().names[j]);
    for (const JointSource& s : map.smpl[j]) {
      const int i = find_name(names, s.joint);
      M23_CHECK(
          i >= 0,
          "map_to_smpl22: {}: joint map '{}' needs joint '{}' (for SMPL '{}'), which the skeleton lacks",
          source, map.name, s.joint, smpl22().names[j]);
      idx[j].emplace_back(i, s.weight);
    }
  }
  const Tensor p = positions.contiguous();
  const int64_t F = p.size(0), J = p.size(1);
  Tensor out = Tensor::empty({F, 22, 3});
  const float* in = p.data();
  float* o = out.data();
  for (int64_t f = 0; f < F; ++f)
    for (size_t j = 0; j < 22; ++j)
      for (int a = 0; a < 3; ++a) {
        double v = 0;
        for (const auto& [i, w] : idx[j]) v += w * in[(f * J + i) * 3 + a];
        o[(f * 22 + static_cast<int64_t>(j)) * 3 + a] = static_cast<float>(v * metres_per_unit);
      }
  return out;
}

Tensor to_humanml3d_convention(const Tensor& joints) {
  Positions p = positions_from_tensor(joints, "to_humanml3d_convention: joints");
  M23_CHECK(p.joints == 22 && p.frames >= 1,
            "to_humanml3d_convention: joints must be (F >= 1, 22, 3), got {}", joints.shape());
  // Frame 0 must have a left-right direction (hips and shoulders), else the facing is undefined.
  const auto [r_hip, l_hip, r_sdr, l_sdr] = hml::kFaceJoints;
  const Vec3* f0 = p.frame(0);
  Vec3 across = (f0[r_hip] - f0[l_hip]) + (f0[r_sdr] - f0[l_sdr]);
  across.y() = 0;
  M23_CHECK(across.norm() > 1e-9,
            "to_humanml3d_convention: frame 0 has no left-right direction (hips and "
            "shoulders coincide)");
  // The same steps as HumanML3D's processing (geometry/humanml3d.h), without its uniform skeleton.
  put_on_floor(p);
  align_first_frame(p);
  return to_tensor(p);
}

Tensor retarget_to_smpl22(const Tensor& positions, const std::vector<std::string>& names, const JointMap& map,
                          std::string_view source) {
  return to_humanml3d_convention(map_to_smpl22(positions, names, map, map.metres_per_unit, source));
}

}  // namespace m23::geometry
