// Retargeting to SMPL-22: joint maps (single joints and weighted means, unknown names), HumanML3D
// placement (floor, origin, facing +z) on a synthetic rest pose turned and moved, and every
// Bandai-Namco clip: constant bone lengths in human ranges, feet on the floor, walking forward.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <numbers>

#include "geometry/amc.h"
#include "geometry/bvh.h"
#include "geometry/retarget.h"
#include "geometry/skeleton.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;

namespace {

// The SMPL-22 rest pose of HumanML3D's reference skeleton (faces +z, left = +x), feet at y = 0.
Tensor rest_pose() {
  const auto& sk = smpl22();
  const auto& off = humanml3d_reference_offsets();
  std::vector<Vec3> p(22);
  for (size_t j = 0; j < 22; ++j)
    p[j] = sk.parents[j] < 0 ? Vec3(Vec3::Zero()) : Vec3(p[static_cast<size_t>(sk.parents[j])] + off[j]);
  double low = 1e9;
  for (const Vec3& v : p) low = std::min(low, v.y());
  Tensor t = Tensor::empty({1, 22, 3});
  for (size_t j = 0; j < 22; ++j)
    for (int a = 0; a < 3; ++a)
      t.set({0, static_cast<int64_t>(j), a}, static_cast<float>(p[j][a] - (a == 1 ? low : 0)));
  return t;
}

// Bone length |joint - parent| of SMPL-22 joint j in frame f of (F, 22, 3).
double bone(const Tensor& t, int64_t f, int j) {
  return distance(point(t, f, j), point(t, f, smpl22().parents[static_cast<size_t>(j)]));
}

// Plausible adult bone lengths in metres per SMPL-22 joint (bone from its parent).
constexpr std::array<std::array<double, 2>, 22> kBoneRange = {
    {{0, 0},       {0.04, 0.2},  {0.04, 0.2},  {0.05, 0.25}, {0.3, 0.55},  {0.3, 0.55},
     {0.05, 0.25}, {0.3, 0.55},  {0.3, 0.55},  {0.02, 0.2},  {0.06, 0.25}, {0.06, 0.25},
     {0.05, 0.3},  {0.03, 0.25}, {0.03, 0.25}, {0.03, 0.3},  {0.05, 0.25}, {0.05, 0.25},
     {0.18, 0.4},  {0.18, 0.4},  {0.15, 0.35}, {0.15, 0.35}}};

// Checks constant, plausible bone lengths of a retargeted clip; returns the largest std.
double check_bones(const Tensor& j, const std::string& name) {
  const int64_t F = j.size(0);
  double worst = 0;
  for (int b = 1; b < 22; ++b) {
    double s = 0, s2 = 0;
    for (int64_t f = 0; f < F; ++f) {
      const double l = bone(j, f, b);
      s += l;
      s2 += l * l;
    }
    const double mean = s / static_cast<double>(F);
    const double sd = std::sqrt(std::max(0.0, s2 / static_cast<double>(F) - mean * mean));
    worst = std::max(worst, sd);
    INFO(name, ": bone ", smpl22().names[static_cast<size_t>(b)], " mean ", mean, " std ", sd);
    CHECK(mean >= kBoneRange[static_cast<size_t>(b)][0]);
    CHECK(mean <= kBoneRange[static_cast<size_t>(b)][1]);
    CHECK(sd < 0.005);
  }
  return worst;
}

}  // namespace

TEST_CASE("retarget: joint maps (single joints, weighted means, unknown names)") {
  // Source skeleton "a","b","c" -> SMPL joint 3 as 0.25 a + 0.75 b, everything else c.
  JointMap m{"test", 0.5, {}};
  for (auto& s : m.smpl) s = {{"c", 1.0}};
  m.smpl[3] = {{"a", 0.25}, {"b", 0.75}};
  const Tensor pos = Tensor::from_vector({1, 3, 3}, {4, 0, 0, 0, 8, 0, 1, 2, 3});
  const Tensor out = map_to_smpl22(pos, {"a", "b", "c"}, m, 0.5, "src.bvh");
  REQUIRE(out.shape() == Shape{1, 22, 3});
  CHECK(distance(point(out, 0, 3), {0.5, 3.0, 0}) < 1e-6);
  CHECK(distance(point(out, 0, 0), {0.5, 1.0, 1.5}) < 1e-6);
  m.smpl[7] = {{"knee_typo", 1.0}};
  CHECK_ERROR(map_to_smpl22(pos, {"a", "b", "c"}, m, 1, "src.bvh"), "src.bvh",
              "joint map 'test' needs joint 'knee_typo' (for SMPL 'left_ankle')");
  CHECK_ERROR(map_to_smpl22(pos, {"a", "b"}, m, 1, "src.bvh"), "src.bvh", "2 joint names");
  CHECK_ERROR(joint_map("bandia"), "joint_map",
              "unknown joint map 'bandia' (known: bandai, cmu, smpl22, hdm05)");
  CHECK(joint_map("hdm05").metres_per_unit == 1.0);
  CHECK(detect_joint_map(smpl22().names, "x").name == "smpl22");
  CHECK_ERROR(detect_joint_map({"a", "b"}, "odd.bvh"), "odd.bvh", "no joint map");
  // Every built-in map's weights sum to 1 per joint.
  for (const auto& name : joint_map_names())
    for (const auto& sources : joint_map(name).smpl) {
      double w = 0;
      for (const auto& s : sources) w += s.weight;
      CHECK(w == doctest::Approx(1.0));
    }
}

TEST_CASE("retarget: HumanML3D placement undoes a turn and a shift of the rest pose") {
  const Tensor rest = rest_pose();
  for (double deg : {90.0, -135.0, 180.0, 10.0}) {
    // Turn the rest pose by `deg` about +y, lift it 0.3 m and move it to (2, -5) in xz.
    const double a = deg * std::numbers::pi / 180;
    Tensor moved = Tensor::empty({2, 22, 3});
    for (int64_t f = 0; f < 2; ++f)
      for (int64_t j = 0; j < 22; ++j) {
        const auto p = point(rest, 0, j);
        moved.set({f, j, 0}, static_cast<float>(std::cos(a) * p[0] + std::sin(a) * p[2] + 2 + f));
        moved.set({f, j, 1}, static_cast<float>(p[1] + 0.3));
        moved.set({f, j, 2}, static_cast<float>(-std::sin(a) * p[0] + std::cos(a) * p[2] - 5));
      }
    const Tensor back = to_humanml3d_convention(moved);
    INFO("turn ", deg);
    // Frame 0: the rest pose with its root at x = z = 0; frame 1 moved 1 m along the turned +x.
    for (int64_t j = 0; j < 22; ++j) {
      auto want = point(rest, 0, j);
      want[0] -= point(rest, 0, 0)[0];
      want[2] -= point(rest, 0, 0)[2];
      CHECK(distance(point(back, 0, j), want) < 1e-5);
      want[0] += std::cos(a);
      want[2] += std::sin(a);
      CHECK(distance(point(back, 1, j), want) < 1e-5);
    }
  }
  CHECK_ERROR(to_humanml3d_convention(Tensor::zeros({2, 21, 3})), "to_humanml3d_convention",
              "(F >= 1, 22, 3)");
  CHECK_ERROR(to_humanml3d_convention(Tensor::zeros({1, 22, 3})), "to_humanml3d_convention", "no left-right");
}

TEST_CASE("retarget: all Bandai-Namco clips import with constant, plausible bones, feet on the floor") {
  const auto dir = shared_data("bandai");
  if (dir.empty()) return;
  std::ifstream tsv(dir / "clips.tsv");
  REQUIRE(tsv.good());
  std::string line;
  std::getline(tsv, line);  // header
  int clips = 0, walks = 0;
  double worst_std = 0;
  int64_t rows = 0;
  while (std::getline(tsv, line)) {
    if (line.empty()) continue;
    ++rows;
    const std::string file = line.substr(0, line.find('\t'));
    const Bvh b = read_bvh(dir / file);
    CHECK(detect_joint_map(b.joint_names(), file).name == "bandai");
    const Tensor j = retarget_to_smpl22(bvh_world_positions(b), b.joint_names(), joint_map("bandai"), file);
    const int64_t F = j.size(0);
    worst_std = std::max(worst_std, check_bones(j, file));
    // The head is well above the feet in frame 0 (standing), the lowest joint touches y = 0.
    INFO(file);
    CHECK(point(j, 0, 15)[1] > 1.0);
    CHECK(point(j, 0, 15)[1] < 2.0);
    // The feet point forward (+z, frame 0's facing from hips and shoulders), so left and right
    // agree; not checked in runs, whose frame 0 can be on the toes mid-stride.
    if (file.find("_run_") == std::string::npos && file.find("_dash_") == std::string::npos)
      CHECK(point(j, 0, 10)[2] - point(j, 0, 7)[2] + point(j, 0, 11)[2] - point(j, 0, 8)[2] > 0);
    // Walking backwards goes -z.
    if (file.find("_walk-back_") != std::string::npos && F > 60)
      CHECK(point(j, 30, 0)[2] - point(j, 0, 0)[2] < -0.2);
    // Walking clips go forward: frame 0 faces +z, so the root travels mostly along +z at first.
    const bool walk = file.find("_walk_") != std::string::npos;
    if (walk && F > 60) {
      ++walks;
      const auto r0 = point(j, 0, 0), r1 = point(j, 30, 0);
      INFO(file, ": root moves ", r1[0] - r0[0], ", ", r1[2] - r0[2], " in 1 s");
      CHECK(r1[2] - r0[2] > 0.3);
      CHECK(r1[2] - r0[2] > 2 * std::abs(r1[0] - r0[0]));
      // A foot is near the floor in (nearly) every frame of a walk.
      int64_t grounded = 0;
      for (int64_t f = 0; f < F; ++f) {
        double low = 1e9;
        for (int k : {7, 8, 10, 11}) low = std::min(low, point(j, f, k)[1]);
        grounded += low < 0.12;
      }
      CHECK(static_cast<double>(grounded) > 0.95 * static_cast<double>(F));
    }
    ++clips;
  }
  // Every row was read, and the table lists every BVH in the folder (the count is the data's, not
  // the test's: shared/ grows).
  int64_t files = 0;
  for (const char* sub : {"d1", "d2"})
    if (std::filesystem::is_directory(dir / sub))
      for (const auto& e : std::filesystem::directory_iterator(dir / sub))
        files += e.path().extension() == ".bvh";
  CHECK(clips == rows);
  CHECK(files == rows);
  CHECK(rows > 0);
  CHECK(walks > 40);
  MESSAGE("Bandai: " << clips << " clips, " << walks << " walks, largest bone-length std " << worst_std
                     << " m");
}

TEST_CASE("ASF/AMC: the HDM05 sample imports with constant, plausible bones") {
  const auto dir = shared_data("hdm05_sample");
  if (dir.empty()) return;
  const Asf asf = read_asf(dir / "HDM_bd.asf");
  CHECK(asf.bones.size() == 30);
  CHECK(asf.metres_per_unit() == doctest::Approx(0.05644).epsilon(1e-3));
  const std::vector<std::string> names = amc_joint_names(asf);
  CHECK(detect_joint_map(names, "HDM_bd.asf").name == "cmu");
  struct Clip {
    const char* file;
    int64_t frames;
  };
  for (const Clip c :
       {Clip{"HDM_bd_kickLFront1Reps_001_120.amc", 161}, Clip{"HDM_bd_squat1Reps_001_120.amc", 140},
        Clip{"HDM_bd_jogLeftCircle4StepsRstart_001_120.amc", 244}}) {
    INFO(c.file);
    const Amc amc = read_amc(dir / c.file, asf);
    CHECK(amc.num_frames == c.frames);
    const Tensor raw = amc_world_positions(asf, amc);
    const Tensor j = retarget_to_smpl22(raw, names, joint_map("hdm05"), c.file);
    const int64_t F = j.size(0);
    for (int b = 1; b < 22; ++b) {
      double s = 0, s2 = 0;
      for (int64_t f = 0; f < F; ++f) {
        const double l = distance(point(j, f, b), point(j, f, smpl22().parents[static_cast<size_t>(b)]));
        s += l;
        s2 += l * l;
      }
      const double mean = s / static_cast<double>(F),
                   sd = std::sqrt(std::max(0.0, s2 / static_cast<double>(F) - mean * mean));
      INFO("bone ", smpl22().names[static_cast<size_t>(b)], " mean ", mean, " std ", sd);
      CHECK(mean > 0.02);
      CHECK(mean < 0.55);
      CHECK(sd < 0.01);
    }
    // Upright at frame 0 (head 1.4..1.9 m), feet forward (+z, the facing of frame 0).
    CHECK(point(j, 0, 15)[1] > 1.4);
    CHECK(point(j, 0, 15)[1] < 1.9);
    CHECK(point(j, 0, 10)[2] - point(j, 0, 7)[2] + point(j, 0, 11)[2] - point(j, 0, 8)[2] > 0.1);
    double low_root = 1e9, travel = 0;
    for (int64_t f = 0; f < F; ++f) {
      low_root = std::min(low_root, point(j, f, 0)[1]);
      travel = std::max(travel, std::hypot(point(j, f, 0)[0], point(j, f, 0)[2]));
    }
    const std::string file = c.file;
    if (file.find("squat") != std::string::npos) CHECK(point(j, 0, 0)[1] - low_root > 0.25);
    if (file.find("jog") != std::string::npos) CHECK(travel > 1.0);
    if (file.find("kick") != std::string::npos) CHECK(travel < 0.6);
  }
}
