// 2D keypoint sets: mapping to SMPL-22 (direct and derived joints, confidence, mask), errors, and
// Penn Action: the values of the data README's conversion check, and the left/right swap checked
// against the camera side of the clips (in back views the subject's left is on the image left).
#include <doctest/doctest.h>

#include "geometry/keypoints.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;

TEST_CASE("keypoints: coco17 and penn13 to SMPL-22 (direct, derived, absent joints)") {
  // coco17, one frame: joint i at (i, 10 i), confidence 0.5 + i / 40.
  std::vector<float> xy, conf;
  for (int i = 0; i < 17; ++i) {
    xy.push_back(static_cast<float>(i));
    xy.push_back(static_cast<float>(10 * i));
    conf.push_back(0.5f + static_cast<float>(i) / 40);
  }
  const KeypointClip coco{KeypointSet::Coco17, Tensor::from_vector({1, 17, 2}, xy),
                          Tensor::from_vector({1, 17}, conf)};
  const Smpl22Keypoints s = to_smpl22(coco);
  REQUIRE(s.xy.shape() == Shape{1, 22, 2});
  // left_knee (SMPL 4) = coco 13; right_wrist (21) = coco 10.
  CHECK(s.xy.at({0, 4, 0}) == 13);
  CHECK(s.confidence.at({0, 4}) == doctest::Approx(0.5 + 13.0 / 40));
  CHECK(s.xy.at({0, 21, 1}) == 100);
  // pelvis = mean of hips 11, 12; neck = shoulders 5, 6; head = ears 3, 4; confidence = min.
  CHECK(s.xy.at({0, 0, 0}) == doctest::Approx(11.5));
  CHECK(s.confidence.at({0, 0}) == doctest::Approx(0.5 + 11.0 / 40));
  CHECK(s.xy.at({0, 12, 1}) == doctest::Approx(55));
  CHECK(s.xy.at({0, 15, 0}) == doctest::Approx(3.5));
  for (int j : {3, 6, 9, 10, 11, 13, 14}) {
    CHECK(!s.present[static_cast<size_t>(j)]);
    CHECK(s.confidence.at({0, j}) == 0);
  }
  int present = 0;
  for (bool p : s.present) present += p;
  CHECK(present == 15);

  const KeypointClip penn{KeypointSet::Penn13, Tensor::ones({2, 13, 2}), Tensor::ones({2, 13})};
  const Smpl22Keypoints p = to_smpl22(penn);
  CHECK(p.present[15]);
  CHECK(!p.present[10]);
  CHECK(keypoint_joint_names(KeypointSet::Penn13)[7] == "left_hip");

  const KeypointClip smpl{KeypointSet::Smpl22, Tensor::arange(44).reshape({1, 22, 2}), Tensor::ones({1, 22})};
  CHECK(max_abs_diff(to_smpl22(smpl).xy, smpl.xy) == 0);

  CHECK_ERROR(keypoint_set("coco18"), "keypoint_set", "unknown joint set 'coco18'");
  CHECK_ERROR(to_smpl22(KeypointClip{KeypointSet::Coco17, Tensor::ones({1, 13, 2}), Tensor::ones({1, 13})}),
              "to_smpl22", "xy must be (F, 17, 2) for coco17");
  CHECK_ERROR(to_smpl22(KeypointClip{KeypointSet::Penn13, Tensor::ones({3, 13, 2}), Tensor::ones({2, 13})}),
              "to_smpl22", "confidence must be (3, 13)");
  CHECK_ERROR(
      to_smpl22(KeypointClip{KeypointSet::Penn13, Tensor::ones({1, 13, 2}), Tensor::full({1, 13}, 1.5f)}),
      "to_smpl22", "outside [0, 1]");
}

TEST_CASE("keypoints: Penn Action clips, values and anatomical sides") {
  const auto dir = shared_data("penn_action");
  if (dir.empty()) return;
  const PennAction pa(dir);
  REQUIRE(pa.clips().size() == 2326);
  int64_t frames = 0;
  for (const auto& c : pa.clips()) frames += c.num_frames;
  CHECK(frames == 163841);
  // The README's conversion check: clip 0001 frame 0 joint 0 (136.5, 71.25); frame 75 joint 6
  // (stored right_wrist) (142.5, 121.5), which the anatomical order calls left_wrist (5).
  const KeypointClip stored = pa.clip(pa.find("0001"), false);
  CHECK(stored.xy.shape() == Shape{151, 13, 2});
  CHECK(stored.xy.at({0, 0, 0}) == 136.5f);
  CHECK(stored.xy.at({0, 0, 1}) == 71.25f);
  CHECK(stored.xy.at({75, 6, 0}) == 142.5f);
  const KeypointClip anat = pa.clip(pa.find("0001"));
  CHECK(anat.xy.at({75, 5, 1}) == 121.5f);
  CHECK(anat.confidence.at({75, 5}) == stored.confidence.at({75, 6}));
  const KeypointClip last = pa.clip(pa.find("2326"), false);
  CHECK(last.xy.at({51, 12, 0}) == 240.0f);
  // Back views: the subject's left shoulder is on the image left (smaller x) after the swap.
  int back = 0, agree = 0;
  for (size_t i = 0; i < pa.clips().size(); ++i) {
    if (pa.clips()[i].action != "bowl" || pa.clips()[i].pose_view != "back") continue;
    const KeypointClip k = pa.clip(i);
    int left_first = 0;
    for (int64_t f = 0; f < k.xy.size(0); ++f) left_first += k.xy.at({f, 1, 0}) < k.xy.at({f, 2, 0});
    ++back;
    agree += 2 * left_first > k.xy.size(0);
  }
  MESSAGE("Penn Action bowl/back clips with the left shoulder on the image left: " << agree << " of "
                                                                                   << back);
  CHECK(back > 150);
  CHECK(agree >= 0.95 * back);
  const Smpl22Keypoints s = to_smpl22(anat);
  CHECK(s.xy.at({75, 20, 1}) == 121.5f);  // SMPL left_wrist
  CHECK_ERROR(pa.find("9999"), "PennAction", "no clip '9999'");
  CHECK_ERROR(PennAction("/nonexistent/penn"), "/nonexistent/penn/keypoints.npy", "");
}
