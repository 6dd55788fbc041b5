// data/merge2d: 2D layouts of different joint sets merged into one: the clips of a penn13 source come
// out as keypoints.h to_smpl22 maps them (what the trainer would do with the source itself: the
// joints Penn Action lacks at confidence 0), splits and captions kept, the licences listed; a
// common joint set is kept as it is; duplicate names, mixed frame rates and a single input are
// errors naming the inputs.
#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "data/import_common.h"
#include "data/layout.h"
#include "data/merge2d.h"
#include "geometry/keypoints.h"
#include "tensor/error.h"
#include "tests/test_datasets_util.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::data;
using m23::testing::TempDir;

namespace {

// An smpl22 clip whose keypoint (f, j) is (10 f + j, 2 j + seed), confidence 1.
Clip2D smpl_clip(const std::string& name, int64_t frames, float seed) {
  std::vector<float> xy, conf;
  for (int64_t f = 0; f < frames; ++f)
    for (int j = 0; j < 22; ++j) {
      xy.push_back(10.0f * static_cast<float>(f) + static_cast<float>(j));
      xy.push_back(2.0f * static_cast<float>(j) + seed);
      conf.push_back(1.0f);
    }
  Clip2D c;
  c.name = name;
  c.keypoints = {geometry::KeypointSet::Smpl22, Tensor::from_vector({frames, 22, 2}, xy),
                 Tensor::from_vector({frames, 22}, conf), 30};
  c.captions = {{"a person squats", "", 0, 0}};
  return c;
}

void write2d(const std::filesystem::path& dir, const std::vector<Clip2D>& clips, const Splits& s,
             const std::string& licence) {
  Imported2D d;
  d.clips = clips;
  d.splits = s;
  d.licence = licence;
  write_imported(dir, d);
}

}  // namespace

TEST_CASE("merge2d: penn13 + smpl22 -> smpl22 as to_smpl22 maps it, splits, captions and licences kept") {
  TempDir tmp;
  const std::vector<Clip2D> penn = {
      m23::testing::clip2d("p1", 6, 0, {{"a person does jumping jacks", "", 0, 0}}),
      m23::testing::clip2d("p2", 4, 5)};
  write2d(tmp / "penn", penn, Splits{{"p1"}, {}, {"p2"}}, "Penn licence");
  write2d(tmp / "styles", {smpl_clip("s1", 5, 1), smpl_clip("s2", 3, 2)}, Splits{{"s1", "s2"}, {}, {}}, "");
  const Imported2D m = merge2d({tmp / "penn", tmp / "styles"});
  REQUIRE(m.clips.size() == 4);
  CHECK(m.splits.train == std::vector<std::string>{"p1", "s1", "s2"});
  CHECK(m.splits.test == std::vector<std::string>{"p2"});
  CHECK(m.licence == "penn: Penn licence | styles: none recorded");
  CHECK(m.summary.clips == 4);
  CHECK(m.summary.frames == 6 + 4 + 5 + 3);
  for (const Clip2D& c : m.clips) CHECK(c.keypoints.set == geometry::KeypointSet::Smpl22);
  // p1 mapped exactly as the trainer maps a penn13 clip.
  const geometry::Smpl22Keypoints want = geometry::to_smpl22(penn[0].keypoints);
  CHECK(m23::testing::same_values(m.clips[0].keypoints.xy, want.xy));
  CHECK(m23::testing::same_values(m.clips[0].keypoints.confidence, want.confidence));
  // The joints Penn Action lacks (spine1-3, feet, collars) carry no confidence; the pelvis is the
  // hips' mean with the smaller of their confidences (clip2d: joint j has confidence (j % 5) / 4;
  // the hips are penn joints 7 and 8: 0.5 and 0.75).
  const float* conf = m.clips[0].keypoints.confidence.data();
  for (int j : {3, 6, 9, 10, 11, 13, 14}) CHECK(conf[j] == 0.0f);
  CHECK(conf[0] == 0.5f);
  const float* xy = m.clips[0].keypoints.xy.data();
  CHECK(xy[0] == doctest::Approx(100.0));         // pelvis x: both hips at 100 + f + seed
  CHECK(xy[1] == doctest::Approx(200.0 + 75.0));  // pelvis y: mean of 200 + 70 and 200 + 80
  // The smpl22 clips unchanged, and the captions along.
  CHECK(m23::testing::same_values(m.clips[2].keypoints.xy, smpl_clip("s1", 5, 1).keypoints.xy));
  REQUIRE(m.clips[0].captions.size() == 1);
  CHECK(m.clips[0].captions[0].text == "a person does jumping jacks");
  // Written and read back as one smpl22 dataset.
  write_imported(tmp / "merged", m);
  CHECK(read_meta2d(tmp / "merged").set == geometry::KeypointSet::Smpl22);
  CHECK(read_clips2d(tmp / "merged", "train").size() == 3);
  CHECK(read_licence(tmp / "merged") == m.licence);
}

TEST_CASE("merge2d: one joint set is kept; bad inputs are errors naming them") {
  TempDir tmp;
  write2d(tmp / "a", {m23::testing::clip2d("a1", 4, 0)}, Splits{{"a1"}, {}, {}}, "");
  write2d(tmp / "b", {m23::testing::clip2d("b1", 4, 0)}, Splits{{}, {"b1"}, {}}, "");
  const Imported2D m = merge2d({tmp / "a", tmp / "b"});
  CHECK(m.clips[1].keypoints.set == geometry::KeypointSet::Penn13);
  CHECK(m.splits.val == std::vector<std::string>{"b1"});
  write2d(tmp / "dup", {m23::testing::clip2d("a1", 4, 0)}, Splits{}, "");
  const std::string dup = m23::testing::error_of([&] { merge2d({tmp / "a", tmp / "dup"}); });
  CHECK(dup.find("'a1'") != std::string::npos);
  CHECK(dup.find((tmp / "dup").string()) != std::string::npos);
  Clip2D slow = m23::testing::clip2d("c1", 4, 0);
  slow.keypoints.fps = 25;
  write2d(tmp / "slow", {slow}, Splits{}, "");
  CHECK(m23::testing::error_of([&] {
          merge2d({tmp / "a", tmp / "slow"});
        }).find("25 fps") != std::string::npos);
  CHECK(m23::testing::error_of([&] { merge2d({tmp / "a"}); }).find("at least two") != std::string::npos);
  CHECK(m23::testing::error_of([&] {
          merge2d({tmp / "a", tmp / "missing"});
        }).find("missing") != std::string::npos);
}
