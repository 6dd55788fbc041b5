// SMPL-22 -> BVH -> SMPL-22: joints made by forward kinematics with random rotations (constant
// bones) come back exactly, also through the text file and in centimetres; the HumanML3D sample
// too; varying bone lengths come back to within their deviation; errors.
#include <doctest/doctest.h>

#include <random>
#include "geometry/bvh_smpl.h"
#include "geometry/kinematics.h"
#include "geometry/retarget.h"
#include "geometry/skeleton.h"
#include "tensor/io_npy.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;

namespace {

// F frames of random local rotations (angles up to ~70 degrees, random facing), a wandering root.
Tensor random_motion(int64_t F, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1);
  Tensor local = Tensor::empty({F, 22, 4}), root = Tensor::empty({F, 3});
  for (int64_t f = 0; f < F; ++f) {
    for (int64_t j = 0; j < 22; ++j) {
      const Vec3 aa = j == 0 ? Vec3(0, 3.0 * U(rng), 0) : Vec3(1.2 * U(rng), 1.2 * U(rng), 1.2 * U(rng));
      const Quat q = axis_angle_to_quat(aa);
      for (int a = 0; a < 4; ++a) local.set({f, j, a}, static_cast<float>(q[a]));
    }
    root.set({f, 0}, static_cast<float>(0.1 * static_cast<double>(f)));
    root.set({f, 1}, static_cast<float>(0.9 + 0.05 * U(rng)));
    root.set({f, 2}, static_cast<float>(-0.3 * static_cast<double>(f)));
  }
  Tensor off = Tensor::empty({22, 3});
  for (int64_t j = 0; j < 22; ++j)
    for (int a = 0; a < 3; ++a)
      off.set({j, a}, static_cast<float>(humanml3d_reference_offsets()[static_cast<size_t>(j)][a]));
  return forward_kinematics(local, root, off);
}

}  // namespace

TEST_CASE("SMPL-22 BVH: write then read gives the same joints (random poses, constant bones)") {
  const Tensor joints = random_motion(25, 7);
  const Bvh b = smpl22_to_bvh(joints, {.fps = 30});
  CHECK(b.joints.size() == 27);             // 22 joints + 5 End Sites
  CHECK(b.num_channels == 22 * 3 + 6 * 3);  // root and 5 translated children have 6 channels
  CHECK(b.fps() == doctest::Approx(30));
  CHECK(b.joints[0].name == "pelvis");
  // In memory (FK of the Bvh) and through the text.
  CHECK(max_abs_diff(bvh_to_smpl22(b), joints) < 2e-5);
  TempDir dir;
  write_bvh(dir / "m.bvh", b);
  const Bvh back = read_bvh(dir / "m.bvh");
  CHECK(max_abs_diff(bvh_to_smpl22(back), joints) < 2e-5);
  // Importers see one chain per bone: bone offsets have the clip's lengths.
  const int knee = back.find("left_knee");
  const auto& o = back.joints[static_cast<size_t>(knee)].offset;
  CHECK(std::hypot(o[0], o[1], o[2]) == doctest::Approx(humanml3d_reference_bone_lengths()[4]).epsilon(1e-5));
  // Centimetres.
  const Bvh cm = smpl22_to_bvh(joints, {.fps = 20, .units_per_metre = 100});
  CHECK(max_abs_diff(bvh_to_smpl22(parse_bvh(format_bvh(cm)), 100), joints) < 2e-5);
  // Rotation channels are continuous (unwrapped) for a smooth motion.
  const Tensor smooth = random_motion(1, 3).expand({10, 22, 3}).contiguous();
  const Bvh s = smpl22_to_bvh(smooth);
  for (int64_t f = 1; f < s.num_frames; ++f)
    for (int c = 0; c < s.num_channels; ++c)
      CHECK(std::abs(s.motion[static_cast<size_t>(f * s.num_channels + c)] -
                     s.motion[static_cast<size_t>(c)]) < 1e-6);
}

TEST_CASE("SMPL-22 BVH: joints that are not a body (all at one point) are refused") {
  CHECK_ERROR(smpl22_to_bvh(Tensor::zeros({10, 22, 3})), "smpl22_to_bvh", "every bone is 0 m long");
}

TEST_CASE("SMPL-22 BVH: varying bone lengths come back within their deviation") {
  Tensor joints = random_motion(12, 11);
  // Stretch every bone of frame f by (1 + 0.02 sin f) about the root: lengths vary by <= 2%.
  Tensor stretched = joints.clone();
  for (int64_t f = 0; f < 12; ++f) {
    const double s = 1 + 0.02 * std::sin(static_cast<double>(f));
    for (int64_t j = 0; j < 22; ++j)
      for (int a = 0; a < 3; ++a)
        stretched.set({f, j, a}, static_cast<float>(joints.at({f, 0, a}) +
                                                    s * (joints.at({f, j, a}) - joints.at({f, 0, a}))));
  }
  const double err = max_abs_diff(bvh_to_smpl22(smpl22_to_bvh(stretched)), stretched);
  CHECK(err > 1e-4);  // not exact: the BVH has one length per bone
  CHECK(err < 0.04);  // 2% of a 1.7 m body along the longest chain
  CHECK_ERROR(smpl22_to_bvh(Tensor::zeros({3, 21, 3})), "smpl22_to_bvh", "(F >= 1, 22, 3)");
  CHECK_ERROR(smpl22_to_bvh(joints, {.fps = 0}), "smpl22_to_bvh", "fps 0 must be > 0");
  Tensor bad = joints.clone();
  bad.set({1, 2, 0}, NAN);
  CHECK_ERROR(smpl22_to_bvh(bad), "smpl22_to_bvh", "not all finite");
}

TEST_CASE("SMPL-22 BVH: the HumanML3D sample round-trips") {
  const auto dir = shared_data("humanml3d_sample");
  if (dir.empty()) return;
  const Tensor joints = load_npy(dir / "new_joints" / "012314.npy");
  REQUIRE(joints.shape() == Shape{170, 22, 3});
  const Bvh b = parse_bvh(format_bvh(smpl22_to_bvh(joints)), "012314.bvh");
  const double err = max_abs_diff(bvh_to_smpl22(b), joints);
  MESSAGE("HumanML3D 012314 -> BVH -> joints: max error " << err << " m");
  CHECK(err < 5e-5);
}
