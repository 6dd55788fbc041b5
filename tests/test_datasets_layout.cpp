// Dataset layouts (data/layout.h): 3D and 2D write -> read round trips, features and
// Mean/Std against joints_to_features and a hand computation, HumanML3D sub-clip captions on a
// hand-built mini HumanML3D tree, the reference sample, splits, and every reading/writing error.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "data/import_common.h"
#include "data/layout.h"
#include "data/stager.h"
#include "geometry/resample.h"
#include "tensor/error.h"
#include "tensor/hash.h"
#include "tensor/io_npy.h"
#include "tests/test_datasets_util.h"

using namespace m23;
using namespace m23::geometry;
using namespace m23::data;
using m23::testing::slurp;
using m23::testing::TempDir;
namespace fs = std::filesystem;

namespace {

void write_file(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << s;
}

// Positions rounded to float32, as the layout stores them.
Tensor as_f32(const Positions& p) { return to_tensor(p); }

}  // namespace

TEST_CASE("layout: 3D write -> read round trip (joints, captions, splits, features, Mean/Std)") {
  TempDir tmp;
  std::vector<Clip3D> clips = {
      m23::testing::clip3d(
          "000001", 80, 20,
          {{"a man walks forward.", "a/DET man/NOUN walk/VERB forward/ADV", 0, 0},
           {"he turns to the left", "he/PRON turn/VERB to/ADP the/DET left/NOUN", 1.5, 3.25}}),
      m23::testing::clip3d("000002", 90, 30, {{"a person strolls", "a/DET person/NOUN stroll/VERB", 0, 0}}),
      m23::testing::clip3d("M000001", 60, 20),
      m23::testing::clip3d("x_3", 45, 20, {{"caption with # inside", "caption/NOUN", 0, 0}})};
  const Splits splits{{"000001", "M000001"}, {"000002"}, {"x_3"}};
  const fs::path dir = tmp / "ds";
  write_dataset3d(dir, clips, splits);

  // The files of the layout, and nothing else next to it (no temporary directory left).
  for (const char* f : {"train.txt", "val.txt", "test.txt", "all.txt", "Mean.npy", "Std.npy",
                        "new_joints/000002.npy", "new_joint_vecs/000002.npy", "texts/M000001.txt"})
    CHECK_MESSAGE(fs::exists(dir / f), f);
  CHECK(tmp.files() == std::vector<std::string>{"ds"});
  CHECK(slurp(dir / "all.txt") == "000001\n000002\nM000001\nx_3\n");
  CHECK(slurp(dir / "train.txt") == "000001\nM000001\n");
  CHECK(slurp(dir / "texts/000001.txt") ==
        "a man walks forward.#a/DET man/NOUN walk/VERB forward/ADV#0.0#0.0\n"
        "he turns to the left#he/PRON turn/VERB to/ADP the/DET left/NOUN#1.5#3.25\n");
  CHECK(slurp(dir / "texts/M000001.txt").empty());

  const std::vector<Clip3D> back = read_clips3d(dir);
  REQUIRE(back.size() == 4);
  CHECK(back[0].name == "000001");
  CHECK(back[0].fps == 20);
  CHECK(m23::testing::same_values(as_f32(back[0].joints), as_f32(clips[0].joints)));  // float precision
  // The 30 fps clip is stored at exactly 20 fps: t = 0, 1.5, ..., 88.5 of its 90 frames = 60 frames,
  // equal to resample_rate (resample_fps spreads 60 frames over all 90: 0.6% fast, another motion).
  CHECK(back[1].joints.frames == 60);
  CHECK(m23::testing::same_values(as_f32(back[1].joints), resample_rate(as_f32(clips[1].joints), 30, 20)));
  CHECK(!m23::testing::same_values(as_f32(back[1].joints), resample_fps(as_f32(clips[1].joints), 30, 20)));
  REQUIRE(back[0].captions.size() == 2);
  CHECK(back[0].captions[1].text == "he turns to the left");
  CHECK(back[0].captions[1].tokens == "he/PRON turn/VERB to/ADP the/DET left/NOUN");
  CHECK(back[0].captions[1].start == 1.5);
  CHECK(back[0].captions[1].end == 3.25);
  CHECK(back[2].captions.empty());
  REQUIRE(back[3].captions.size() == 1);
  CHECK(back[3].captions[0].text == "caption with # inside");
  CHECK(read_clips3d(dir, "val").at(0).name == "000002");
  CHECK(read_split(dir, "train") == splits.train);
  CHECK(read_split(dir, "test") == splits.test);

  // new_joint_vecs are the features of new_joints; Mean/Std those of the train split's rows.
  std::vector<Tensor> train_rows;
  for (const Clip3D& c : back) {
    const Tensor feat = load_npy(dir / "new_joint_vecs" / (c.name + ".npy"));
    CHECK(feat.shape() == Shape{c.joints.frames - 1, 263});
    CHECK(m23::testing::same_values(feat, joints_to_features(as_f32(c.joints))));
    if (c.name == "000001" || c.name == "M000001") train_rows.push_back(feat);
  }
  const Tensor mean = load_npy(dir / "Mean.npy"), sd = load_npy(dir / "Std.npy");
  REQUIRE(mean.shape() == Shape{263});
  // Channel 3 (root height), by hand over the 79 + 59 train rows.
  double s = 0, s2 = 0, n = 0;
  for (const Tensor& t : train_rows)
    for (int64_t r = 0; r < t.size(0); ++r) {
      s += t.at({r, 3});
      s2 += static_cast<double>(t.at({r, 3})) * t.at({r, 3});
      ++n;
    }
  CHECK(n == 79 + 59);
  CHECK(mean.at({3}) == doctest::Approx(s / n).epsilon(1e-6));
  CHECK(sd.at({3}) == doctest::Approx(std::sqrt(s2 / n - (s / n) * (s / n))).epsilon(1e-3));
  // Std is one value per block (HumanML3D's cal_mean_variance).
  for (int d = hml::kRic; d < hml::kRot; ++d) CHECK(sd.at({d}) == sd.at({hml::kRic}));
  for (int d = hml::kFeet; d < 263; ++d) CHECK(sd.at({d}) == sd.at({hml::kFeet}));
}

TEST_CASE("layout: feature_mean_std blocks and the clamp of a constant block") {
  // Two rows: channel d is d and d + 2·(d % 3) -> per-channel std (d % 3); the feet block (259..262)
  // is constant, so its std is clamped to 1.
  std::vector<float> v(2 * 263);
  for (int d = 0; d < 263; ++d) {
    v[static_cast<size_t>(d)] = static_cast<float>(d);
    v[static_cast<size_t>(263 + d)] = static_cast<float>(d + (d < hml::kFeet ? 2 * (d % 3) : 0));
  }
  const MeanStd ms = feature_mean_std({Tensor::from_vector({2, 263}, v)});
  CHECK(ms.mean.at({5}) == doctest::Approx(5 + 2));
  CHECK(ms.std.at({0}) == 0 + 1.0f);                        // channel 0 alone: std 0 -> clamped to 1
  CHECK(ms.std.at({1}) == doctest::Approx((1 + 2) / 2.0));  // channels 1, 2
  CHECK(ms.std.at({3}) == 1.0f);                            // channel 3 alone: 3 % 3 = 0 -> constant -> 1
  double ric = 0;
  for (int d = hml::kRic; d < hml::kRot; ++d) ric += d % 3;
  CHECK(ms.std.at({10}) == doctest::Approx(ric / (hml::kRot - hml::kRic)));
  CHECK(ms.std.at({260}) == 1.0f);
  CHECK_ERROR(feature_mean_std({}), "feature_mean_std", "no feature rows");
}

TEST_CASE("layout: 2D write -> read round trip and meta.json") {
  TempDir tmp;
  const std::vector<Clip2D> clips = {m23::testing::clip2d("a1", 50, 0, {{"a person waves", "", 0, 0}}),
                                     m23::testing::clip2d("a2", 7, 3)};
  write_dataset2d(tmp / "kp", clips, Splits{{"a1"}, {}, {"a2"}});
  const std::string meta = slurp(tmp / "kp/meta.json");
  CHECK(meta.find("\"joint_set\": \"penn13\"") != std::string::npos);
  CHECK(meta.find("\"fps\": 30") != std::string::npos);
  const std::vector<Clip2D> back = read_clips2d(tmp / "kp");
  REQUIRE(back.size() == 2);
  CHECK(back[0].keypoints.set == KeypointSet::Penn13);
  CHECK(back[0].keypoints.fps == 30);
  CHECK(m23::testing::same_values(back[0].keypoints.xy, clips[0].keypoints.xy));
  CHECK(m23::testing::same_values(back[1].keypoints.confidence, clips[1].keypoints.confidence));
  REQUIRE(back[0].captions.size() == 1);
  CHECK(back[0].captions[0].text == "a person waves");
  CHECK(read_clips2d(tmp / "kp", "test").at(0).name == "a2");
  CHECK(read_meta2d(tmp / "kp").set == KeypointSet::Penn13);
}

TEST_CASE("layout: a mini HumanML3D tree with sub-clip captions") {
  // Real HumanML3D files: (F, 22, 3) joints at 20 fps, texts with tokens and nan or 0.0 times,
  // CRLF line ends in one file, no all.txt.
  TempDir tmp;
  const fs::path d = tmp.path();
  const Tensor j100 = as_f32(m23::testing::walking_clip(100)), j150 = as_f32(m23::testing::walking_clip(150));
  fs::create_directories(d / "new_joints");
  save_npy(d / "new_joints/000010.npy", j150);
  save_npy(d / "new_joints/000011.npy", j100);
  save_npy(d / "new_joints/000012.npy", as_f32(m23::testing::walking_clip(30)));  // too short for HumanML3D
  write_file(d / "texts/000010.txt",
             "a man walks.#a/DET man/NOUN walk/VERB#0.0#0.0\n"
             "then he runs#then/ADV he/PRON run/VERB#1.0#4.0\n"        // frames [20, 80)
             "brief step#brief/ADJ step/NOUN#0.5#1.5\n"                // 20 frames: too short
             "he walks again#he/PRON walk/VERB again/ADV#nan#nan\n");  // whole clip
  write_file(d / "texts/000011.txt", "only a part#only/ADV a/DET part/NOUN#0.1#2.6\r\n\r\n");  // [2, 52)
  write_file(d / "texts/000012.txt", "short#short/ADJ#0.0#0.0\n");
  write_file(d / "train.txt", "000010\n000011\n");
  write_file(d / "test.txt", "000012\n");

  ReadReport rr;
  const std::vector<Clip3D> whole = read_clips3d(d, "all", ReadOptions{false, 40, 200}, &rr);
  CHECK(rr.listed == 3);
  CHECK(rr.loaded == 2);
  CHECK(rr.out_of_range == 1);
  REQUIRE(whole.size() == 2);
  REQUIRE(whole[0].captions.size() == 4);
  CHECK(whole[0].captions[3].start == 0);  // nan -> 0
  CHECK(whole[1].captions[0].end == 2.6);

  SubclipReport sr;
  const std::vector<Clip3D> clips = expand_subclips(whole, {}, &sr);
  CHECK(sr.whole == 1);
  CHECK(sr.subclips == 2);
  CHECK(sr.skipped_length == 1);
  CHECK(sr.no_whole_caption == 1);
  REQUIRE(clips.size() == 3);
  CHECK(clips[0].name == "000010");
  REQUIRE(clips[0].captions.size() == 2);
  CHECK(clips[0].captions[1].text == "he walks again");
  CHECK(clips[0].joints.frames == 150);
  CHECK(clips[1].name == "000010#20-80");
  CHECK(clips[1].joints.frames == 60);
  REQUIRE(clips[1].captions.size() == 1);
  CHECK(clips[1].captions[0].text == "then he runs");
  CHECK(clips[1].captions[0].start == 0);
  // Frame 0 of the sub-clip is frame 20 of the clip.
  CHECK(m23::testing::same_values(as_f32(clips[1].joints), j150.slice(0, 20, 80)));
  CHECK(clips[2].name == "000011#2-52");
  CHECK(m23::testing::same_values(as_f32(clips[2].joints), j100.slice(0, 2, 52)));
}

TEST_CASE("layout: the HumanML3D reference sample loads (one clip, no texts)") {
  const fs::path dir = m23::testing::shared_data("humanml3d_sample");
  if (dir.empty()) return;
  // Its split files list all 29,228 names but it holds one clip: a clear error, or skip with a count.
  CHECK_ERROR(read_clips3d(dir, "train"), "new_joints/000001.npy", "missing (listed in train.txt");
  ReadReport r;
  const std::vector<Clip3D> clips = read_clips3d(dir, "all", ReadOptions{true, 0, 0}, &r);
  REQUIRE(clips.size() == 1);
  CHECK(r.listed == 23384 + 1460 + 4384);
  CHECK(r.missing == r.listed - 1);
  CHECK(!r.has_texts);
  CHECK(clips[0].name == "012314");
  CHECK(clips[0].joints.frames == 170);
  CHECK(clips[0].captions.empty());
  CHECK(clips[0].joints(0, 0).y() == doctest::Approx(load_npy(dir / "new_joints/012314.npy").at({0, 0, 1})));
  // Uncaptioned: kept whole by expand_subclips (the batcher gives it the caption "").
  CHECK(expand_subclips(clips).size() == 1);
  // HumanML3D's own Std.npy is one value per feature block, as feature_mean_std makes it.
  const Tensor sd = load_npy(dir / "Std.npy");
  const int blocks[] = {0, 1, 3, 4, hml::kRot, hml::kVel, hml::kFeet, 263};
  for (size_t b = 0; b + 1 < std::size(blocks); ++b)
    for (int d = blocks[b]; d < blocks[b + 1]; ++d) CHECK(sd.at({d}) == sd.at({blocks[b]}));
  CHECK(sd.at({0}) != sd.at({1}));
}

TEST_CASE("layout: make_splits is deterministic, follows the fractions and keeps mirrored copies along") {
  std::vector<std::string> names;
  for (int i = 0; i < 2000; ++i) names.push_back(fmt::format("{:06}", i));
  for (int i = 0; i < 2000; ++i) names.push_back(fmt::format("M{:06}", i));
  const Splits a = make_splits(names, 0.1, 0.2, 7), b = make_splits(names, 0.1, 0.2, 7);
  CHECK(a.train == b.train);
  CHECK(a.test == b.test);
  CHECK(a.train.size() + a.val.size() + a.test.size() == names.size());
  CHECK(std::abs(static_cast<double>(a.test.size()) / 4000 - 0.2) < 0.03);
  CHECK(std::abs(static_cast<double>(a.val.size()) / 4000 - 0.1) < 0.03);
  const std::set<std::string> test(a.test.begin(), a.test.end());
  for (const auto& n : a.test)
    if (n[0] != 'M') CHECK(test.count("M" + n));
  CHECK(make_splits(names, 0.1, 0.2, 8).test != a.test);
  CHECK(make_splits(names, 0, 0, 1).train.size() == names.size());
  CHECK_ERROR(make_splits(names, 0.6, 0.5, 1), "make_splits", "sum <= 1");
}

// Pinned with the code before the hashes were shared (one FNV-1a for splits, per-clip choices and the
// trainer's data fingerprint): existing datasets' splits and captions must not move.
TEST_CASE("layout: the split and per-clip hashes are pinned (splits and captions never move)") {
  std::vector<std::string> names;
  for (int i = 0; i < 12; ++i) names.push_back(fmt::format("clip{}", i));
  names.push_back("Mclip3");
  const Splits s = make_splits(names, 0.25, 0.25, 5);
  CHECK(s.test == std::vector<std::string>{"clip0", "clip3", "clip8", "Mclip3"});
  CHECK(s.val == std::vector<std::string>{"clip1", "clip2", "clip5", "clip6", "clip11"});
  CHECK(s.train == std::vector<std::string>{"clip4", "clip7", "clip9", "clip10"});
  CHECK(name_hash("") == 0x552d3fb62b3c344fULL);
  CHECK(name_hash("walk_001") == 0xd71e94d8ce8e9e48ULL);
  CHECK(name_hash("walk_001", 0x6361707469) == 0x86cb233db0e23185ULL);
  CHECK(name_hash("clip#3", 42) == 0x2366466cf3a9cce3ULL);

  // The shared hash itself (tensor/hash.h), against the values of the three copies it replaced:
  // FNV-1a 64 (make_splits), the same continued with 0xff separators (the trainer's data
  // fingerprint, stored in checkpoints) and splitmix64's finaliser.
  CHECK(fnv1a("") == 0xcbf29ce484222325ULL);
  CHECK(fnv1a("a") == 0xaf63dc4c8601ec8cULL);
  CHECK(fnv1a("walk_001") == 0x8b5fdf06cd9da2fcULL);
  CHECK(fnv1a("M012345") == 0x9e6c46f6cc238d43ULL);
  CHECK(fnv1a("caf\xc3\xa9") == 0x48e8823acfa40d89ULL);  // bytes >= 0x80 taken as unsigned
  CHECK(fnv1a("lk_001", fnv1a("wa")) == fnv1a("walk_001"));
  CHECK(mix64(fnv1a("walk_001") ^ mix64(7)) == 0xf9480468fece84a3ULL);
  const auto fingerprint = [](const std::vector<std::string>& parts) {
    uint64_t h = kFnv1aOffset;
    for (const auto& p : parts) h = fnv1a("\xff", fnv1a(p, h));
    return h;
  };
  CHECK(fingerprint({"3d", "2d"}) == 0xb37f02c5a82b4f1aULL);
  CHECK(fingerprint({"3d", "a:50", "b:40", "2d", "v:0"}) == 0x4be80cedd7a60e87ULL);
}

TEST_CASE("layout: errors name the file and what is wrong; a failed write leaves nothing") {
  TempDir tmp;
  const fs::path d = tmp / "ds";
  write_dataset3d(d, {m23::testing::clip3d("c1", 50)}, Splits{{"c1"}, {}, {}});

  // Non-empty output directory: refused, untouched.
  const std::string before = slurp(d / "all.txt");
  CHECK_ERROR(write_dataset3d(d, {m23::testing::clip3d("c2", 50)}, Splits{}), "write_dataset3d",
              "exists and is not empty");
  CHECK(slurp(d / "all.txt") == before);
  // An empty directory is fine.
  fs::create_directories(tmp / "empty");
  write_dataset3d(tmp / "empty", {m23::testing::clip3d("c2", 50)}, Splits{});
  CHECK(read_clips3d(tmp / "empty").size() == 1);

  // Bad clips: nothing is left behind.
  Clip3D nan_clip = m23::testing::clip3d("c3", 50);
  nan_clip.joints(7, 3).x() = std::numeric_limits<double>::quiet_NaN();
  CHECK_ERROR(write_dataset3d(tmp / "w1", {nan_clip}, Splits{}), "clip 'c3'",
              "frame 7 joint 3 is not finite");
  CHECK_ERROR(write_dataset3d(tmp / "w2", {m23::testing::clip3d("c4", 50)}, Splits{{"nope"}, {}, {}}),
              "train split", "'nope', which is not one of the clips");
  CHECK_ERROR(write_dataset3d(tmp / "w3", {m23::testing::clip3d("a/b", 50)}, Splits{}), "write_dataset3d",
              "character other than");
  CHECK_ERROR(
      write_dataset3d(tmp / "w4", {m23::testing::clip3d("c5", 50, 20, {{"x\ny", "", 0, 0}})}, Splits{}),
      "clip 'c5'", "line break");
  CHECK_ERROR(
      write_dataset3d(tmp / "w5", {m23::testing::clip3d("c6", 50), m23::testing::clip3d("c6", 40)}, Splits{}),
      "write_dataset3d", "not unique");
  CHECK_ERROR(write_dataset3d(tmp / "w6", {m23::testing::clip3d("c7", 50)}, Splits{{"c7"}, {"c7"}, {}}),
              "clip 'c7'", "in both the train and the val split");
  // A failure after the staging directory exists (too few frames for the features) removes it too.
  CHECK_ERROR(
      write_dataset3d(tmp / "w7", {m23::testing::clip3d("c8", 50), m23::testing::clip3d("c9", 1)}, Splits{}),
      "clip 'c9'", "need at least 2");
  CHECK(tmp.files() == std::vector<std::string>{"ds", "empty"});

  // Reading: missing file, wrong shape, NaN, malformed texts line.
  fs::remove(d / "new_joints/c1.npy");
  CHECK_ERROR(read_clips3d(d), "new_joints/c1.npy", "missing (listed in all.txt");
  ReadReport r;
  CHECK(read_clips3d(d, "all", ReadOptions{true, 0, 0}, &r).empty());
  CHECK(r.missing == 1);
  save_npy(d / "new_joints/c1.npy", Tensor::zeros({50, 21, 3}));
  CHECK_ERROR(read_clips3d(d), "new_joints/c1.npy", "expected shape (F, 22, 3)");
  Tensor bad = Tensor::zeros({50, 22, 3});
  bad.set({9, 1, 2}, std::numeric_limits<float>::infinity());
  save_npy(d / "new_joints/c1.npy", bad);
  CHECK_ERROR(read_clips3d(d), "new_joints/c1.npy", "at frame 9 is not finite");
  save_npy(d / "new_joints/c1.npy", Tensor::zeros({50, 22, 3}));
  write_file(d / "texts/c1.txt", "fine#fine/ADJ#0.0#0.0\n\nbroken line without fields\n");
  CHECK_ERROR(read_clips3d(d), "texts/c1.txt:3", "expected caption#tokens#start#end");
  write_file(d / "texts/c1.txt", "fine#fine/ADJ#zero#0.0\n");
  CHECK_ERROR(read_clips3d(d), "texts/c1.txt:1", "start 'zero' is not a time");
  fs::remove(d / "texts/c1.txt");
  CHECK_ERROR(read_clips3d(d), "texts/c1.txt", "missing");
  CHECK_ERROR(read_clips3d(d, "train_val"), "train_val.txt", "no such split file");
  CHECK_ERROR(read_clips3d(tmp.path()), "read_clips3d", "no new_joints/ directory");

  // 2D: unknown joint set, bad confidence, mixed sets.
  write_dataset2d(tmp / "kp", {m23::testing::clip2d("k1", 5, 0)}, Splits{});
  write_file(tmp / "kp/meta.json", "{\"joint_set\": \"coco18\", \"fps\": 30}");
  CHECK_ERROR(read_clips2d(tmp / "kp"), "meta.json", "unknown joint set 'coco18'");
  write_file(tmp / "kp/meta.json", "{\"joint_set\": \"penn13\", \"fps\": 30");
  CHECK_ERROR(read_clips2d(tmp / "kp"), "meta.json", "not valid JSON");
  write_file(tmp / "kp/meta.json", "{\"joint_set\": \"penn13\", \"fps\": 30}");
  save_npy(tmp / "kp/confidence/k1.npy", Tensor::full({5, 13}, 2.0f));
  CHECK_ERROR(read_clips2d(tmp / "kp"), "confidence/k1.npy", "outside [0, 1]");
  save_npy(tmp / "kp/confidence/k1.npy", Tensor::full({4, 13}, 1.0f));
  CHECK_ERROR(read_clips2d(tmp / "kp"), "confidence/k1.npy", "expected shape (5, 13)");
  Clip2D coco = m23::testing::clip2d("k2", 5, 0);
  coco.keypoints.fps = 25;
  CHECK_ERROR(write_dataset2d(tmp / "kp2", {m23::testing::clip2d("k1", 5, 0), coco}, Splits{}),
              "write_dataset2d", "one joint set and fps per dataset");
}

TEST_CASE("stager: one staged directory for the layouts and the importers; failures leave nothing") {
  TempDir tmp;
  {  // Not committed: nothing is left; committed: the directory appears (a trailing slash is fine).
    StagingDir s(tmp / "a", "test");
    CHECK(fs::is_directory(s.path()));
  }
  CHECK(tmp.files().empty());
  {
    StagingDir s(tmp.path() / "b" / "", "test");
    std::ofstream(s.path() / "f.txt") << "x";
    s.commit();
  }
  CHECK(tmp.files() == std::vector<std::string>{"b"});
  CHECK_ERROR(StagingDir(tmp / "b", "test"), "test", "exists and is not empty");
  write_file(tmp / "file", "x");
  CHECK_ERROR(StagingDir(tmp / "file", "test"), "test", "exists and is not a directory");
  fs::remove(tmp / "file");

  // write_imported: the layout, holdout.txt and licence.txt in one staging directory.
  Imported3D d;
  d.clips = {m23::testing::clip3d("c1", 50), m23::testing::clip3d("c2", 50)};
  d.splits = Splits{{"c1"}, {}, {}};
  d.holdout = {"c2"};
  d.licence = "CC0";
  write_imported(tmp / "ok", d);
  CHECK(read_clips3d(tmp / "ok", "holdout").size() == 1);
  CHECK(read_licence(tmp / "ok") == "CC0");
  CHECK_ERROR(write_imported(tmp / "ok", d), "write_imported", "not an empty directory");
  // A failure after the layout's files were written (a bad licence) removes them too.
  d.licence = "two\nlines";
  CHECK_ERROR(write_imported(tmp / "bad", d), "licence.txt", "one line");
  CHECK(tmp.files() == std::vector<std::string>{"b", "ok"});
}

TEST_CASE("licence.txt: written atomically, read back trimmed, absent is empty, bad ones are errors") {
  TempDir tmp;
  const fs::path d = tmp / "data";
  fs::create_directories(d);
  CHECK(read_licence(d).empty());
  write_licence(d, "  CC BY-NC 4.0: some data \n");
  CHECK(read_licence(d) == "CC BY-NC 4.0: some data");
  CHECK_ERROR(write_licence(d, "   "), "licence.txt", "empty");
  CHECK_ERROR(write_licence(d, "two\nlines"), "licence.txt", "one line");
  CHECK_ERROR(write_licence(d, std::string(kMaxLicence + 1, 'x')), "licence.txt", "characters");
  CHECK(read_licence(d) == "CC BY-NC 4.0: some data");  // a refused write changes nothing
  {
    std::ofstream f(d / "licence.txt");
    f << "one\ntwo\n";
  }
  CHECK_ERROR(read_licence(d), "licence.txt", "one line");
  {
    std::ofstream f(d / "licence.txt");
    f << std::string(5000, 'x');
  }
  CHECK_ERROR(read_licence(d), "licence.txt", "larger than a licence");
}
