// The dataset importers (data/import_*.h, synth2d.h): captions, splits, holdout,
// the Bandai/HDM05/Penn Action data (a handful of clips each; skipped without ../shared/data),
// the Penn Action left/right fact, synth2d's camera and detector model, and read-back of every
// output through the layout readers.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

#include "data/import_amc.h"
#include "data/import_bandai.h"
#include "data/import_penn.h"
#include "data/synth2d.h"
#include "geometry/kinematics.h"
#include "geometry/skeleton.h"
#include "tensor/io_npy.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;
using namespace m23::data;
using m23::testing::TempDir;

namespace {

bool contains_any(const std::string& s, std::initializer_list<const char*> words) {
  return std::any_of(words.begin(), words.end(),
                     [&](const char* w) { return s.find(w) != std::string::npos; });
}

std::vector<std::string> texts(const std::vector<Caption>& c) {
  std::vector<std::string> t;
  for (const auto& x : c) t.push_back(x.text);
  return t;
}

// A person walking along +z at 1.2 m/s with swinging legs and arms, 20 fps, HumanML3D bones.
Clip3D walking(const std::string& name, int64_t frames) {
  Rotations q(frames, 22, quat_identity());
  std::vector<Vec3> root(static_cast<size_t>(frames));
  const auto rx = [](double a) { return Quat(std::cos(a / 2), std::sin(a / 2), 0, 0); };
  for (int64_t t = 0; t < frames; ++t) {
    const double s = static_cast<double>(t) / 20, ph = 6.0 * s;
    q(t, 1) = rx(0.4 * std::sin(ph));
    q(t, 2) = rx(-0.4 * std::sin(ph));
    q(t, 16) = rx(-0.3 * std::sin(ph));
    q(t, 17) = rx(0.3 * std::sin(ph));
    root[static_cast<size_t>(t)] = Vec3(0, 0.95, 1.2 * s);
  }
  Clip3D c;
  c.name = name;
  c.fps = 20;
  c.joints = forward_kinematics(q, root, humanml3d_reference_offsets());
  c.captions = {Caption{"a person walks forward.", "", 0, 0}};
  return c;
}

bool in_split(const Splits& s, const std::string& n) {
  for (const auto* v : {&s.train, &s.val, &s.test})
    if (std::find(v->begin(), v->end(), n) != v->end()) return true;
  return false;
}

}  // namespace

TEST_CASE("import: Bandai captions name the content's verb and the style, deterministic") {
  const auto c = texts(bandai_captions("dataset-1", "walk", "happy", "dataset-1_walk_happy_001"));
  REQUIRE(c.size() >= 3);
  CHECK(std::set<std::string>(c.begin(), c.end()).size() == c.size());
  for (const auto& t : c) {
    INFO(t);
    CHECK(t.find("walk") != std::string::npos);
    CHECK(contains_any(t, {"happ", "cheer", "joy"}));
  }
  CHECK(texts(bandai_captions("dataset-1", "walk", "happy", "dataset-1_walk_happy_001")) == c);
  // Other takes of the same labels get other phrasings (the hash of the name picks them).
  std::set<std::vector<std::string>> variants;
  for (int i = 1; i <= 10; ++i)
    variants.insert(
        texts(bandai_captions("dataset-1", "walk", "happy", fmt::format("dataset-1_walk_happy_{:03d}", i))));
  CHECK(variants.size() >= 4);
  for (const auto& t : texts(bandai_captions("dataset-1", "kick", "normal", "k")))
    CHECK(t.find("kick") != std::string::npos);
  for (const auto& t : texts(bandai_captions("dataset-1", "walk-left", "sad", "w"))) {
    INFO(t);
    CHECK(t.find("left") != std::string::npos);
    CHECK(contains_any(t, {"sad", "gloom", "sorrow", "downcast", "heavy heart"}));
  }
  // Dataset-2 "normal" adds no style words; dataset-1 "normal" does.
  const auto plain = texts(
      bandai_captions("dataset-2", "wave-right-hand", "normal", "dataset-2_wave-right-hand_normal_007"));
  REQUIRE(plain.size() >= 3);
  for (const auto& t : plain) {
    INFO(t);
    CHECK(contains_any(t, {"waves the right hand", "waves with the right arm"}));
    CHECK(!contains_any(t, {"normal", "ordinary", "relaxed"}));
  }
  for (const auto& t : texts(bandai_captions("dataset-1", "bow", "normal", "b")))
    CHECK(contains_any(t, {"normal", "ordinary", "relaxed"}));
  CHECK_ERROR(bandai_captions("dataset-1", "fly", "happy", "x_fly"), "x_fly", "unknown content 'fly'");
  CHECK_ERROR(bandai_captions("dataset-1", "walk", "sleepy", "x"), "bandai_captions",
              "unknown style 'sleepy'");
}

TEST_CASE("import: long clips split into <= 10 s segments, each placed again") {
  Clip3D c = walking("long", 450);  // 22.5 s at 20 fps -> 3 segments of 150
  const auto parts = split_long_clip(c, 10);
  REQUIRE(parts.size() == 3);
  CHECK(parts[0].name == "long_000");
  CHECK(parts[2].name == "long_002");
  int64_t total = 0;
  for (const auto& p : parts) {
    CHECK(p.joints.frames == 150);
    CHECK(p.captions.size() == 1);
    // Frame 0 at the origin (xz), as HumanML3D places every clip.
    CHECK(std::abs(p.joints(0, 0).x()) < 1e-5);
    CHECK(std::abs(p.joints(0, 0).z()) < 1e-5);
    total += p.joints.frames;
  }
  CHECK(total == 450);
  // HumanML3D's loader keeps F < 200 at 20 fps: 200 frames are two segments, 199 one.
  CHECK(split_long_clip(walking("w", 200), 10).size() == 2);
  CHECK(split_long_clip(walking("w", 199), 10).size() == 1);
  CHECK(split_long_clip(walking("w", 450), 0).size() == 1);
}

TEST_CASE("import: Bandai clips import, read back, holdout contents absent from train/val/test") {
  const auto dir = m23::testing::shared_data("bandai");
  if (dir.empty()) return;
  BandaiImportOptions o;
  o.only = {"dataset-1_walk_happy_001", "dataset-1_walk_proud_002", "dataset-1_kick_normal_001",
            "dataset-1_bow_sad_001", "dataset-2_wave-left-hand_normal_001"};
  o.holdout_contents = {"kick"};
  o.val_fraction = 0.3;
  o.test_fraction = 0.3;
  const Imported3D d = import_bandai(dir, o);
  // kick_normal_001: 358 frames at 30 fps = 238 at 20 -> 2 segments; walk_proud_002: 304 -> 202 -> 2.
  REQUIRE(d.clips.size() == 7);
  CHECK(d.holdout ==
        std::vector<std::string>{"dataset-1_kick_normal_001_000", "dataset-1_kick_normal_001_001"});
  for (const auto& h : d.holdout) CHECK(!in_split(d.splits, h));
  CHECK(d.splits.train.size() + d.splits.val.size() + d.splits.test.size() == 5);
  // Segments of one take stay in one split.
  const auto where = [&](const std::string& n) {
    return std::find(d.splits.train.begin(), d.splits.train.end(), n) != d.splits.train.end() ? 0
           : std::find(d.splits.val.begin(), d.splits.val.end(), n) != d.splits.val.end()     ? 1
                                                                                              : 2;
  };
  CHECK(where("dataset-1_walk_proud_002_000") == where("dataset-1_walk_proud_002_001"));
  // Deterministic.
  const Imported3D again = import_bandai(dir, o);
  CHECK(again.splits.train == d.splits.train);
  CHECK(again.splits.test == d.splits.test);
  for (const auto& c : d.clips) {
    INFO(c.name);
    CHECK(c.fps == 20);
    CHECK(c.captions.size() >= 3);
    if (c.name == "dataset-1_walk_happy_001") {
      CHECK(c.joints.frames == 142);  // t = 0, 1.5, ..., 211.5 of its 213 frames at 30 fps
      // Walking forward: the root travels along +z (HumanML3D's facing at frame 0).
      CHECK(c.joints(c.joints.frames - 1, 0).z() > 1.0);
    }
  }
  TempDir tmp;
  write_imported(tmp / "out", d);
  CHECK(std::filesystem::exists(tmp / "out" / "holdout.txt"));
  // The licence travels: the README's CC BY-NC 4.0, in licence.txt.
  CHECK(read_licence(tmp / "out") == kBandaiLicence);
  CHECK(std::string(kBandaiLicence).find("CC BY-NC 4.0") == 0);
  const auto back = read_clips3d(tmp / "out", "all");
  REQUIRE(back.size() == d.clips.size());
  CHECK(back[0].captions.size() == d.clips[0].captions.size());
  CHECK(back[0].captions[0].text == d.clips[0].captions[0].text);
  CHECK(read_clips3d(tmp / "out", "holdout").size() == 2);
  CHECK(read_clips3d(tmp / "out", "train").size() == d.splits.train.size());
  // A failed import overwrites nothing: the directory now exists and is not empty.
  CHECK_ERROR(write_imported(tmp / "out", d), "out", "not an empty directory");
  BandaiImportOptions bad = o;
  bad.holdout_contents = {"dive"};
  CHECK_ERROR(import_bandai(dir, bad), "holdout_contents", "unknown content 'dive'");
}

TEST_CASE("import: a bad option value names the option, not a command-line flag") {
  PennImportOptions o;
  o.sides = "bogus";
  try {
    (void)import_penn("/nonexistent", o);
    FAIL("no error");
  } catch (const OptionError& e) {
    CHECK(e.option() == "sides");
    CHECK(std::string(e.what()) == "import-penn: sides: must be auto, stored or swap, not 'bogus'");
    CHECK(std::string(e.what()).find("--") == std::string::npos);
  }
}

TEST_CASE("import: HDM05 class names and captions, labels files") {
  CHECK(hdm05_class("HDM_bd_kickLFront1Reps_001_120") == "kickLFront1Reps");
  CHECK(hdm05_class("HDM_bd_jogLeftCircle4StepsRstart_001_120") == "jogLeftCircle4StepsRstart");
  CHECK(hdm05_class("HDM_tr_squat3Reps_012") == "squat3Reps");
  CHECK(hdm05_class("01_02").empty());
  const auto kick = hdm05_class_captions("kickLFront1Reps");
  REQUIRE(kick.size() == 3);
  for (const auto& k : kick) {
    CHECK(k.find("kick") != std::string::npos);
    CHECK(k.find("left") != std::string::npos);
  }
  CHECK(hdm05_class_captions("kickRFront2Reps")[0] == "a person kicks forward with the right leg twice.");
  const auto jog = hdm05_class_captions("jogLeftCircle4StepsRstart");
  CHECK(jog[0] == "a person jogs four steps in a circle to the left, starting with the right foot.");
  CHECK(hdm05_class_captions("squat3Reps")[1] == "someone does a squat three times.");
  CHECK(hdm05_class_captions("flyAway1Reps").empty());
  CHECK(hdm05_class_captions("kickLFront1RepsXstart").empty());

  const AmcLabels l = parse_amc_labels(
      "# comment\n\nsquat1Reps\ta person squats.\tsomeone squats.\r\nbd/x.amc\tx\n", "lab.tsv");
  REQUIRE(l.size() == 2);
  CHECK(l.at("squat1Reps").size() == 2);
  CHECK(l.at("squat1Reps")[1] == "someone squats.");
  CHECK(l.count("bd/x") == 1);  // ".amc" is dropped from keys
  CHECK_ERROR(parse_amc_labels("a\tb\nsquat1Reps\n", "lab.tsv"), "lab.tsv:2", "expected KEY<TAB>caption");
  CHECK_ERROR(parse_amc_labels("a\tb\n\na\tc\n", "lab.tsv"), "lab.tsv:3", "key 'a' already given on line 1");
  CHECK_ERROR(parse_amc_labels("a\tb\t\n", "lab.tsv"), "lab.tsv:1", "empty caption");
  CHECK_ERROR(parse_amc_labels("a\tb#c\n", "l.tsv"), "l.tsv:1", "'#'");
}

TEST_CASE("import: the HDM05 sample imports with the built-in classes; unknown classes are errors") {
  const auto dir = m23::testing::shared_data("hdm05_sample");
  if (dir.empty()) return;
  AmcImportOptions o;
  o.val_fraction = o.test_fraction = 0;
  const Imported3D d = import_amc(dir, o);
  REQUIRE(d.clips.size() == 3);
  std::map<std::string, const Clip3D*> by;
  for (const auto& c : d.clips) by[c.name] = &c;
  const Clip3D& kick = *by.at("HDM_bd_kickLFront1Reps_001_120");
  // Every 6th of its 161 frames at 120 fps (0, 6, ..., 156), as HumanML3D converts: 27 frames at 20
  // fps of the same 1.3 s (int(161 * 20 / 120) = 26 spread over all 161 ran 3.8% fast).
  CHECK(kick.joints.frames == 27);
  CHECK(kick.captions[0].text == "a person kicks forward with the left leg.");
  CHECK(by.at("HDM_bd_squat1Reps_001_120")->joints.frames == 24);
  CHECK(d.splits.train.size() == 3);
  // Bones are metres: the squat's head is ~1.5-1.8 m above the floor in its first frame.
  CHECK(by.at("HDM_bd_squat1Reps_001_120")->joints(0, 15).y() == doctest::Approx(1.6).epsilon(0.15));

  TempDir tmp;
  write_imported(tmp / "out", d);
  CHECK(read_clips3d(tmp / "out").size() == 3);

  // An unknown class: an error naming it, or skipped and counted.
  const auto tree = tmp / "tree";
  std::filesystem::create_directories(tree / "bd");
  std::filesystem::copy_file(dir / "HDM_bd.asf", tree / "bd" / "HDM_bd.asf");
  std::filesystem::copy_file(dir / "HDM_bd_squat1Reps_001_120.amc",
                             tree / "bd" / "HDM_bd_squat1Reps_001_120.amc");
  std::filesystem::copy_file(dir / "HDM_bd_squat1Reps_001_120.amc",
                             tree / "bd" / "HDM_bd_flyAway1Reps_001_120.amc");
  CHECK_ERROR(import_amc(tree), "bd/HDM_bd_flyAway1Reps_001_120.amc (class flyAway1Reps)",
              "without captions");
  AmcImportOptions skip;
  skip.skip_unlabelled = true;
  const Imported3D s = import_amc(tree, skip);
  CHECK(s.clips.size() == 1);
  CHECK(s.summary.skipped.at("unlabelled") == 1);
  std::filesystem::remove(tree / "bd" / "HDM_bd_squat1Reps_001_120.amc");
  CHECK_ERROR(import_amc(tree, skip), "import-amc", "no labelled .amc files (1 unlabelled skipped)");
  std::filesystem::copy_file(dir / "HDM_bd_squat1Reps_001_120.amc",
                             tree / "bd" / "HDM_bd_squat1Reps_001_120.amc");
  // A labels file gives the unknown class captions and overrides the table by path.
  {
    std::ofstream f(tmp / "labels.tsv");
    f << "flyAway1Reps\ta person flaps both arms.\n"
      << "bd/HDM_bd_squat1Reps_001_120.amc\ta person does one squat.\tsomeone squats once.\n";
  }
  AmcImportOptions lab;
  lab.labels = tmp / "labels.tsv";
  const Imported3D with = import_amc(tree, lab);
  REQUIRE(with.clips.size() == 2);
  CHECK(with.clips[0].captions[0].text == "a person flaps both arms.");
  CHECK(with.clips[1].captions.size() == 2);
  CHECK(with.clips[1].captions[0].text == "a person does one squat.");

  // A CMU-style tree: subject folders with NN.asf and NN_MM.amc, captions only from labels.
  const auto cmu = tmp / "cmu";
  std::filesystem::create_directories(cmu / "subjects" / "07");
  std::filesystem::copy_file(dir / "HDM_bd.asf", cmu / "subjects" / "07" / "07.asf");
  std::filesystem::copy_file(dir / "HDM_bd.asf", cmu / "subjects" / "07" / "07b.asf");
  std::filesystem::copy_file(dir / "HDM_bd_squat1Reps_001_120.amc", cmu / "subjects" / "07" / "07_01.amc");
  CHECK_ERROR(import_amc(cmu), "subjects/07/07_01.amc", "without captions");
  {
    std::ofstream f(tmp / "cmu.tsv");
    f << "subjects/07/07_01\ta person squats down.\n";
  }
  AmcImportOptions cl;
  cl.labels = tmp / "cmu.tsv";
  const Imported3D c = import_amc(cmu, cl);
  REQUIRE(c.clips.size() == 1);
  CHECK(c.clips[0].name == "07_01");
  CHECK(c.clips[0].captions[0].text == "a person squats down.");
  std::vector<AmcEntry> none;
  const auto entries = find_amc_entries(cmu, read_amc_labels(tmp / "cmu.tsv"), &none);
  REQUIRE(entries.size() == 1);
  CHECK(entries[0].asf.filename() == "07.asf");  // the name prefix picks it among two
}

TEST_CASE("import: Penn Action's stored left joints are the subject's right (front/back views)") {
  const auto dir = m23::testing::shared_data("penn_action");
  if (dir.empty()) return;
  const PennAction data(dir);
  const PennSideReport r = penn_side_analysis(data);
  MESSAGE("\n" << r.describe());
  // Facing the camera ("front"), the subject's left shoulder is at larger image x; seen from the
  // back, at smaller x. The stored left_* joints do the opposite.
  const PennSideCount& front = r.by_view.at("front");
  const PennSideCount& back = r.by_view.at("back");
  CHECK(front.frames > 10000);
  CHECK(back.frames > 10000);
  CHECK(front.shoulder_fraction() < 0.05);
  CHECK(front.hip_fraction() < 0.05);
  CHECK(back.shoulder_fraction() > 0.8);
  CHECK(back.hip_fraction() > 0.8);
  CHECK(r.verdict() == -1);
}

TEST_CASE("import: Penn Action clips import with the subject's sides, confidence = visibility") {
  const auto dir = m23::testing::shared_data("penn_action");
  if (dir.empty()) return;
  PennImportOptions o;
  o.only = {"0001", "0979", "1605", "2326"};
  const Imported2D d = import_penn(dir, o);
  REQUIRE(d.clips.size() == 4);
  CHECK(d.clips[0].name == "penn_0001");
  // 0001 and 2326 are test clips, 1605 a train clip (clips.tsv); 0979 jump_rope has points outside its image.
  CHECK(std::find(d.splits.test.begin(), d.splits.test.end(), "penn_0001") != d.splits.test.end());
  CHECK(std::find(d.splits.test.begin(), d.splits.test.end(), "penn_2326") != d.splits.test.end());
  CHECK(in_split(d.splits, "penn_1605"));
  CHECK(std::find(d.splits.test.begin(), d.splits.test.end(), "penn_1605") == d.splits.test.end());
  CHECK(d.summary.remarks.at("kept with keypoints outside the stated image") == 1);
  // The arrays read independently: imported joint j is stored joint j with the pairs swapped.
  const HostArray kp = read_npy(dir / "keypoints.npy"), vis = read_npy(dir / "visibility.npy");
  const std::vector<float> xy = kp.to_float();
  const Clip2D& c = d.clips[2];  // 1605: first_frame 114841 (data README)
  REQUIRE(c.keypoints.xy.size(0) == 157);
  const int swap[13] = {0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11};
  int64_t mismatches = 0;
  for (int64_t f = 0; f < 157; ++f)
    for (int j = 0; j < 13; ++j) {
      const int64_t row = 114841 + f, s = swap[j];
      mismatches +=
          c.keypoints.confidence.at({f, j}) != (vis.bytes[static_cast<size_t>(row * 13 + s)] ? 1.0f : 0.0f);
      mismatches += c.keypoints.xy.at({f, j, 0}) != xy[static_cast<size_t>((row * 13 + s) * 2)];
    }
  CHECK(mismatches == 0);
  CHECK(c.keypoints.xy.at({0, 0, 0}) == 333.0f);  // head, data README's conversion check
  CHECK(c.captions[0].text.find("sit-up") != std::string::npos);
  for (const auto& a : penn_actions()) CHECK(penn_action_captions(a).size() >= 3);
  CHECK(penn_action_captions("bowl")[0].text.find("bowl") != std::string::npos);
  CHECK_ERROR(penn_action_captions("juggle"), "import-penn", "unknown action 'juggle'");
  TempDir tmp;
  write_imported(tmp / "penn", d);
  const auto back = read_clips2d(tmp / "penn");
  REQUIRE(back.size() == 4);
  CHECK(back[2].keypoints.set == KeypointSet::Penn13);
  CHECK(m23::testing::max_abs_diff(back[2].keypoints.confidence, c.keypoints.confidence) == 0);
}

TEST_CASE("synth2d: deterministic for a seed; noise-free output re-projects the 3D joints exactly") {
  const Clip3D clip = walking("w", 80);
  Synth2DOptions o;
  o.seed = 7;
  const Synth2DView a = synth2d_view(clip, 0, o), b = synth2d_view(clip, 0, o);
  CHECK(m23::testing::max_abs_diff(a.clip.keypoints.xy, b.clip.keypoints.xy) == 0);
  CHECK(m23::testing::max_abs_diff(a.clip.keypoints.confidence, b.clip.keypoints.confidence) == 0);
  o.seed = 8;
  CHECK(m23::testing::max_abs_diff(synth2d_view(clip, 0, o).clip.keypoints.xy, a.clip.keypoints.xy) > 1);

  o.detector_errors = false;
  const Synth2DView v = synth2d_view(clip, 0, o);
  const int64_t F = v.joints.size(0);
  CHECK(F == 119);  // 80 frames at 20 fps (0 .. 3.95 s) -> exactly 30 fps: 0, 1/30, .. 3.933 s
  REQUIRE(v.cameras.size() == static_cast<size_t>(F));
  double err = 0, box_err = 0;
  for (int64_t t = 0; t < F; ++t)
    for (int j = 0; j < 22; ++j) {
      const Eigen::Vector3d X(v.joints.at({t, j, 0}), v.joints.at({t, j, 1}), v.joints.at({t, j, 2}));
      const Eigen::Vector2d p = v.cameras[static_cast<size_t>(t)].project(X, Projection::Perspective);
      err = std::max({err, std::abs(p.x() - v.clean.at({t, j, 0})), std::abs(p.y() - v.clean.at({t, j, 1}))});
      const double bx = (p.x() - v.box_cx) * v.box_scale + o.box_size / 2;
      box_err = std::max(box_err, std::abs(bx - v.clip.keypoints.xy.at({t, j, 0})));
    }
  CHECK(err < 1e-3);
  CHECK(box_err < 1e-3);
  CHECK(m23::testing::max_abs_diff(v.pixels, v.clean) == 0);
  // A real camera: 50 mm on 1920 px, the person filling 40-70 % of the 1080-px height at the start.
  CHECK(v.cameras[0].intrinsics().focal == doctest::Approx(50.0 / 36 * 1920));
  const double h0 = v.clean.at({0, 15, 1}) - v.clean.at({0, 10, 1});
  CHECK(std::abs(h0) > 0.3 * 1080);
  CHECK(std::abs(h0) < 0.75 * 1080);
  // The camera moves (dolly, pan, shake) but the person stays in the picture.
  CHECK((v.cameras[0].position() - v.cameras[F - 1].position()).norm() > 1e-3);
  CHECK(v.out_of_frame == 0);
  // Box normalisation: the keypoints fill the 480-px crop with the 1.2 margin.
  double lo = 1e9, hi = -1e9;
  for (float x : v.clip.keypoints.xy.to_vector()) lo = std::min<double>(lo, x), hi = std::max<double>(hi, x);
  CHECK(lo >= 0);
  CHECK(hi <= 480);
  CHECK(hi - lo > 480 / 1.2 * 0.5);
}

TEST_CASE("synth2d: noise statistics, dropped joints, coco17, read-back") {
  const Clip3D clip = walking("w", 200);
  Synth2DOptions o;
  o.noise = 0.01;
  o.jitter = 0;
  o.occluded_factor = 1;
  o.drop = 0;
  const Synth2DView v = synth2d_view(clip, 0, o);
  const int64_t F = v.clean.size(0);
  // The asked std: 1 % of the person's image height in each frame (computed here from the exact projections).
  double s2 = 0;
  int64_t n = 0;
  for (int64_t t = 0; t < F; ++t) {
    double lo = 1e9, hi = -1e9;
    for (int j = 0; j < 22; ++j)
      lo = std::min<double>(lo, v.clean.at({t, j, 1})), hi = std::max<double>(hi, v.clean.at({t, j, 1}));
    const double sigma = 0.01 * (hi - lo);
    for (int j = 0; j < 22; ++j)
      for (int c = 0; c < 2; ++c) {
        const double e = (v.pixels.at({t, j, c}) - v.clean.at({t, j, c})) / sigma;
        s2 += e * e;
        ++n;
      }
  }
  CHECK(std::sqrt(s2 / n) == doctest::Approx(1.0).epsilon(0.1));

  o.drop = 0.1;
  o.jitter = 0.004;
  const Synth2DView d = synth2d_view(clip, 0, o);
  int64_t dropped = 0;
  for (int64_t k = 0; k < F * 22; ++k)
    if (d.dropped[static_cast<size_t>(k)]) {
      ++dropped;
      CHECK(d.confidence.data()[k] == 0);
      CHECK(d.clip.keypoints.confidence.data()[k] == 0);
    }
  const double frac = static_cast<double>(dropped) / static_cast<double>(F * 22);
  CHECK(frac > 0.08);
  CHECK(frac < 0.22);  // 0.1, doubled for the joints behind the body
  for (float c : d.confidence.to_vector()) {
    CHECK(c >= 0);
    CHECK(c <= 0.98f);
  }

  o.joint_set = KeypointSet::Coco17;
  o.views = 2;
  const Synth2DView c0 = synth2d_view(clip, 0, o), c1 = synth2d_view(clip, 1, o);
  CHECK(c0.clip.name == "w_v0");
  CHECK(c1.clip.name == "w_v1");
  REQUIRE(c0.clip.keypoints.xy.shape() == Shape{F, 17, 2});
  CHECK(c0.clip.keypoints.confidence.at({3, 0}) == 0);  // nose: SMPL has none
  // Views spread evenly: the two cameras stand on opposite sides.
  const Eigen::Vector3d r0(c0.joints.at({0, 0, 0}), 0, c0.joints.at({0, 0, 2}));
  Eigen::Vector3d p0 = c0.cameras[0].position() - r0, p1 = c1.cameras[0].position() - r0;
  p0.y() = p1.y() = 0;
  CHECK(p0.normalized().dot(p1.normalized()) < -0.99);

  // Through the layouts: a 3D dataset -> synth2d -> read back.
  TempDir tmp;
  Imported3D in;
  in.clips = {walking("a", 60), walking("b", 90), walking("c", 50)};
  in.splits.train = {"a"};
  in.splits.test = {"b"};
  in.holdout = {"c"};  // held out of the 3D data: its 2D goes to train
  in.licence = "L: the 3D data's";
  write_imported(tmp / "in3d", in);
  Synth2DOptions so;
  so.views = 2;
  so.joint_set = KeypointSet::Coco17;
  const Imported2D out = synth2d(tmp / "in3d", so);
  CHECK(out.clips.size() == 6);
  CHECK(out.splits.train == std::vector<std::string>{"a_v0", "a_v1", "c_v0", "c_v1"});
  CHECK(out.splits.test == std::vector<std::string>{"b_v0", "b_v1"});
  write_imported(tmp / "out2d", out);
  CHECK(read_licence(tmp / "out2d") == "L: the 3D data's");  // rendered from it: its licence
  const auto back = read_clips2d(tmp / "out2d", "test");
  REQUIRE(back.size() == 2);
  CHECK(back[0].keypoints.set == KeypointSet::Coco17);
  CHECK(back[0].keypoints.fps == 30);
  CHECK(back[0].captions[0].text == "a person walks forward.");
  CHECK(m23::testing::max_abs_diff(back[1].keypoints.xy, out.clips[3].keypoints.xy) == 0);
}

namespace {
// A penn13 clip of F frames: a standing pose whose wrists go up and down once (sin over one full
// period: it ends where it starts) when `returns`, or rise steadily (it ends at its farthest) when
// not; the whole figure drifts `drift` pixels per frame in x.
KeypointClip one_repetition(int64_t F, bool returns, float drift) {
  KeypointClip c;
  c.set = KeypointSet::Penn13;
  c.xy = Tensor::zeros({F, 13, 2});
  c.confidence = Tensor::ones({F, 13});
  const float pose[13][2] = {{0, -60}, {-15, -45}, {15, -45}, {-18, -20}, {18, -20}, {-20, 0}, {20, 0},
                             {-10, 0}, {10, 0},    {-10, 30}, {10, 30},   {-10, 60}, {10, 60}};
  for (int64_t f = 0; f < F; ++f) {
    const double s = static_cast<double>(f) / static_cast<double>(F - 1);
    const float lift = static_cast<float>(returns ? 70 * std::sin(M_PI * s) * std::sin(M_PI * s) : 70 * s);
    for (int j = 0; j < 13; ++j) {
      c.xy.data()[(f * 13 + j) * 2] = 200 + pose[j][0] + drift * static_cast<float>(f);
      c.xy.data()[(f * 13 + j) * 2 + 1] = 150 + pose[j][1] - (j == 5 || j == 6 ? lift : 0.f);
    }
  }
  c.confidence.data()[5] = 0.f;  // one invisible joint, copied along
  return c;
}
}  // namespace

TEST_CASE("import: one repetition played back to back; whether a clip ends where it starts") {
  const KeypointClip rep = one_repetition(20, true, 0.5f), away = one_repetition(20, false, 0.f);
  CHECK(penn_return_ratio(rep) < 0.01);
  CHECK(penn_return_ratio(away) == doctest::Approx(1.0));
  CHECK(penn_return_ratio(one_repetition(20, true, 0.f)) < 0.01);
  const KeypointClip r3 = repeat_repetitions(rep, 3);
  REQUIRE(r3.xy.size(0) == 20 + 2 * 19);
  CHECK(r3.set == KeypointSet::Penn13);
  // Copy k is the clip without its first frame, shifted by k times the hips' drift over one copy
  // (19 frames x 0.5 px): the figure goes on drifting at 0.5 px per frame across the seams.
  for (int64_t g = 0; g < r3.xy.size(0); ++g) {
    const int64_t k = g == 0 ? 0 : (g - 1) / 19, f = g == 0 ? 0 : g - 19 * k;
    for (int j = 0; j < 13; ++j) {
      CHECK(r3.xy.at({g, j, 0}) == doctest::Approx(rep.xy.at({f, j, 0}) + 9.5f * static_cast<float>(k)));
      CHECK(r3.xy.at({g, j, 1}) == rep.xy.at({f, j, 1}));
      CHECK(r3.confidence.at({g, j}) == rep.confidence.at({f, j}));
    }
    if (g > 0) CHECK(r3.xy.at({g, 7, 0}) - r3.xy.at({g - 1, 7, 0}) == doctest::Approx(0.5f));
  }
  CHECK(repeat_repetitions(rep, 1).xy.size(0) == 20);
  CHECK_ERROR(repeat_repetitions(rep, 0), "repeat_repetitions", "times must be in [1, 1000]");
  CHECK(penn_repetition_actions().size() == 6);
}

TEST_CASE("import: Penn Action's one-repetition clips repeated to a length, the others as recorded") {
  const auto dir = m23::testing::shared_data("penn_action");
  if (dir.empty()) return;
  PennImportOptions o;
  o.only = {"0001", "1040"};  // baseball_pitch (test), jumping_jacks (27 frames: closed, open, closed)
  o.repeat_seconds = 6;
  o.all_train = true;
  const Imported2D d = import_penn(dir, o);
  REQUIRE(d.clips.size() == 2);
  CHECK(d.clips[0].keypoints.xy.size(0) == 151);  // a pitch is not a repetition exercise
  const int64_t F = d.clips[1].keypoints.xy.size(0);
  CHECK(F >= 180);
  CHECK((F - 27) % 26 == 0);
  CHECK(d.summary.remarks.at("repetitions played back to back to 6 s") == 1);
  CHECK(d.splits.test.empty());  // --all-train: the test clip 0001 trains too
  CHECK(in_split(d.splits, "penn_0001"));
  o.repeat_max_return = 0.0;  // nothing ends exactly where it starts: kept once, counted
  const Imported2D once = import_penn(dir, o);
  CHECK(once.clips[1].keypoints.xy.size(0) == 27);
  CHECK(once.summary.remarks.at("repetition clips not ending where they start (kept once)") == 1);
}
