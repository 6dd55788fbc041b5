// Training batches (data/batching.h, mirror.h, prefetch.h): the same batches for a seed
// across thread counts and prefetch depths, crops within bounds and equal to the resampled clip,
// masks consistent with lengths, mirroring (twice = identity, x negated, joints and caption words
// swapped), 20 -> 30 fps frame counts, caption draws, 2D batches in SMPL-22 order, and errors of
// the background workers reaching the consumer.
#include <doctest/doctest.h>

#include <atomic>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "data/batching.h"
#include "data/mirror.h"
#include "data/prefetch.h"
#include "geometry/resample.h"
#include "tensor/error.h"
#include "tests/test_datasets_util.h"

using namespace m23;
using namespace m23::geometry;
using namespace m23::data;

namespace {

std::vector<Clip3D> some_clips() {
  std::vector<Clip3D> clips;
  for (int i = 0; i < 7; ++i)
    clips.push_back(m23::testing::clip3d(fmt::format("c{}", i), 40 + 23 * i, 20,
                                         {{fmt::format("a person walks and turns left {}", i), "", 0, 0},
                                          {"raises the right hand", "", 0, 0},
                                          {"only a part", "", 0.5, 2.0}}));
  clips.push_back(m23::testing::clip3d("nocap", 60));
  clips.push_back(m23::testing::clip3d("short", 20));  // 30 frames at 30 fps < 40: left out
  return clips;
}

bool same(const Batch3D& a, const Batch3D& b) {
  return a.index == b.index && m23::testing::same_values(a.joints, b.joints) && a.lengths == b.lengths &&
         m23::testing::same_values(a.mask, b.mask) && a.captions == b.captions && a.names == b.names &&
         a.starts == b.starts && a.mirrored == b.mirrored;
}

std::vector<Batch3D> run(const std::vector<Clip3D>& clips, BatchOptions o, int n) {
  Batcher3D batcher(clips, o);
  std::vector<Batch3D> out;
  for (int i = 0; i < n; ++i) out.push_back(batcher.next());
  return out;
}

}  // namespace

TEST_CASE("batching: same seed -> identical batches for any thread count and prefetch depth") {
  const auto clips = some_clips();
  BatchOptions o;
  o.batch_size = 5;
  o.seed = 11;
  o.prefetch = 0;
  const auto ref = run(clips, o, 6);
  for (auto [threads, prefetch] : {std::pair{1, 1}, std::pair{2, 1}, std::pair{2, 4}, std::pair{1, 3}}) {
    o.threads = threads;
    o.prefetch = prefetch;
    const auto got = run(clips, o, 6);
    for (size_t i = 0; i < ref.size(); ++i)
      CHECK_MESSAGE(same(got[i], ref[i]), threads, " threads, prefetch ", prefetch);
  }
  // batch(i) is the i-th of next().
  const Batcher3D b(clips, o);
  CHECK(same(b.batch(4), ref[4]));
  // Another seed gives other batches.
  o.seed = 12;
  const auto other = run(clips, o, 6);
  int differ = 0;
  for (size_t i = 0; i < ref.size(); ++i) differ += !same(other[i], ref[i]);
  CHECK(differ == 6);
}

TEST_CASE("batching: crops, lengths and masks; 20 -> 30 fps; epochs visit every clip once") {
  const auto clips = some_clips();
  BatchOptions o;
  o.batch_size = 4;
  o.seed = 3;
  o.min_frames = 45;
  o.max_frames = 120;
  o.prefetch = 0;
  Batcher3D batcher(clips, o);
  CHECK(batcher.clips() == 8);
  CHECK(batcher.dropped_short() == 1);
  std::map<std::string, const Clip3D*> by_name;
  for (const auto& c : clips) by_name[c.name] = &c;
  std::map<std::string, int> visits;
  for (int b = 0; b < 6; ++b) {  // 24 samples = 3 epochs of 8 clips
    const Batch3D batch = batcher.batch(b);
    const int64_t fmax = batch.joints.size(1);
    REQUIRE(batch.joints.shape() == Shape{4, fmax, 22, 3});
    REQUIRE(batch.mask.shape() == Shape{4, fmax});
    int64_t longest = 0;
    for (int i = 0; i < 4; ++i) {
      const Clip3D& c = *by_name.at(batch.names[static_cast<size_t>(i)]);
      const int64_t L = batch.lengths[static_cast<size_t>(i)], s = batch.starts[static_cast<size_t>(i)];
      const int64_t f30 = c.joints.frames * 3 / 2;  // int(1.5 F)
      CHECK(resampled_length(c.joints.frames, 20, 30) == f30);
      CHECK(L >= 45);
      CHECK(L <= std::min<int64_t>(120, f30));
      CHECK(s + L <= f30);
      longest = std::max(longest, L);
      for (int64_t f = 0; f < fmax; ++f) CHECK(batch.mask.at({i, f}) == (f < L ? 1.0f : 0.0f));
      // The crop is frames [s, s + L) of the clip resampled to 30 fps (mirrored when flagged).
      Tensor want = resample_fps(to_tensor(c.joints), 20, 30).slice(0, s, s + L);
      if (batch.mirrored[static_cast<size_t>(i)]) want = mirror_points(want);
      CHECK(m23::testing::same_values(batch.joints.select(0, i).slice(0, 0, L), want));
      if (L < fmax)
        CHECK(batch.joints.select(0, i).slice(0, L, fmax).to_vector() ==
              std::vector<float>((fmax - L) * 66, 0.0f));
      ++visits[c.name];
    }
    CHECK(fmax == longest);
    if (b == 1) {  // the first 8 samples are one epoch: every clip once
      CHECK(visits.size() == 8);
      for (const auto& [n, v] : visits) CHECK_MESSAGE(v == 1, n);
    }
  }
  for (const auto& [n, v] : visits) CHECK_MESSAGE(v == 3, n);

  // A 101-frame 20 fps clip has int(151.5) = 151 frames at 30 fps: a 151-frame crop starts at 0 or 1.
  BatchOptions full = o;
  full.min_frames = 151;
  full.max_frames = 151;
  full.batch_size = 16;
  const Batch3D b = Batcher3D({m23::testing::clip3d("x", 101)}, full).batch(0);
  for (int i = 0; i < 16; ++i) CHECK(b.starts[static_cast<size_t>(i)] <= 1);
  CHECK(b.joints.size(1) == 151);
  full.min_frames = 152;
  full.max_frames = 160;
  CHECK_ERROR(Batcher3D({m23::testing::clip3d("x", 101)}, full), "batcher",
              "no clips of at least 152 frames");
  full.min_frames = 200;
  CHECK_ERROR(Batcher3D({m23::testing::clip3d("x", 101)}, full), "Batcher3D", "min_frames <= max_frames");
}

TEST_CASE("batching: captions drawn per clip; sub-clip captions ignored; none -> \"\"") {
  const auto clips = some_clips();
  BatchOptions o;
  o.batch_size = 16;
  o.mirror_probability = 0;
  o.prefetch = 0;
  Batcher3D batcher(clips, o);
  std::map<std::string, std::set<std::string>> seen;
  for (int b = 0; b < 10; ++b) {
    const Batch3D batch = batcher.batch(b);
    for (size_t i = 0; i < batch.names.size(); ++i) seen[batch.names[i]].insert(batch.captions[i]);
  }
  CHECK(seen["c3"] == std::set<std::string>{"a person walks and turns left 3", "raises the right hand"});
  CHECK(seen["nocap"] == std::set<std::string>{""});
}

TEST_CASE("mirroring: twice is the identity, x negated, left/right joints and words swapped") {
  const Tensor j = to_tensor(m23::testing::walking_clip(30));
  const Tensor m = mirror_points(j);
  CHECK(m23::testing::same_values(mirror_points(m), j));
  // Mirrored left hip (1) = original right hip (2) with x negated; the pelvis (0) keeps y, z.
  CHECK(m.at({5, 1, 0}) == -j.at({5, 2, 0}));
  CHECK(m.at({5, 1, 1}) == j.at({5, 2, 1}));
  CHECK(m.at({5, 21, 2}) == j.at({5, 20, 2}));
  CHECK(m.at({5, 0, 0}) == -j.at({5, 0, 0}));
  CHECK(m.at({5, 15, 1}) == j.at({5, 15, 1}));
  const auto& idx = smpl22_mirror_index();
  for (int a = 0; a < 22; ++a) CHECK(idx[static_cast<size_t>(idx[static_cast<size_t>(a)])] == a);
  CHECK(idx[13] == 14);
  CHECK(idx[9] == 9);
  const Tensor conf = Tensor::arange(22).reshape({1, 22});
  CHECK(mirror_joint_values(conf).at({0, 16}) == 17);
  CHECK(mirror_caption("A man waves his Left hand, then turns right.") ==
        "A man waves his Right hand, then turns left.");
  const Clip3D c = m23::testing::clip3d("000007", 40, 20,
                                        {{"steps to the left", "step/VERB to/ADP the/DET left/NOUN", 0, 0}});
  const Clip3D mc = mirror_clip(c);
  CHECK(mc.name == "M000007");
  CHECK(mc.captions[0].text == "steps to the right");
  CHECK(mc.captions[0].tokens == "step/VERB to/ADP the/DET right/NOUN");
  CHECK(m23::testing::same_values(to_tensor(mc.joints), mirror_points(to_tensor(c.joints))));
  CHECK_ERROR(mirror_points(Tensor::zeros({3, 21, 3})), "mirror_points", "(..., 22, C)");

  // In batches: p = 1 mirrors every sample of the p = 0 batch of the same seed (same crops).
  auto clips = some_clips();
  BatchOptions o;
  o.batch_size = 6;
  o.prefetch = 0;
  o.mirror_probability = 0;
  const Batch3D plain = Batcher3D(clips, o).batch(2);
  o.mirror_probability = 1;
  const Batch3D mirrored = Batcher3D(clips, o).batch(2);
  CHECK(mirrored.starts == plain.starts);
  CHECK(m23::testing::same_values(mirrored.joints, mirror_points(plain.joints)));
  for (size_t i = 0; i < plain.captions.size(); ++i) {
    CHECK(mirrored.mirrored[i] == 1);
    CHECK(mirrored.captions[i] == mirror_caption(plain.captions[i]));
  }
  CHECK(mirrored.captions != plain.captions);
  // p = 0.5: about half.
  o.mirror_probability = 0.5;
  o.batch_size = 400;
  const Batch3D half = Batcher3D(clips, o).batch(0);
  int n = 0;
  for (uint8_t v : half.mirrored) n += v;
  CHECK(n > 150);
  CHECK(n < 250);
}

TEST_CASE("batching: 2D batches in SMPL-22 order with confidence, mirrored in image x") {
  std::vector<Clip2D> clips = {m23::testing::clip2d("p1", 60, 0, {{"jumps to the left", "", 0, 0}}),
                               m23::testing::clip2d("p2", 45, 5, {{"squats", "", 0, 0}})};
  BatchOptions o;
  o.batch_size = 3;
  o.prefetch = 2;
  o.threads = 2;
  o.mirror_probability = 0;
  Batcher2D batcher(clips, o);
  const Batch2D b = batcher.next();
  REQUIRE(b.keypoints.size(2) == 22);
  REQUIRE(b.confidence.shape() == Shape{3, b.keypoints.size(1), 22});
  for (int i = 0; i < 3; ++i) {
    const Clip2D& c = b.names[static_cast<size_t>(i)] == "p1" ? clips[0] : clips[1];
    const int64_t s = b.starts[static_cast<size_t>(i)];
    // SMPL 4 (left_knee) = penn13 joint 9 (left_knee): x = 100 + frame + seed, y = 290.
    CHECK(b.keypoints.at({i, 0, 4, 0}) == c.keypoints.xy.at({s, 9, 0}));
    CHECK(b.keypoints.at({i, 0, 4, 1}) == 290);
    CHECK(b.confidence.at({i, 0, 4}) == c.keypoints.confidence.at({s, 9}));
    CHECK(b.confidence.at({i, 0, 3}) == 0);  // spine1: absent from penn13
  }
  CHECK(!b.present[3]);
  CHECK(b.present[4]);
  o.mirror_probability = 1;
  o.prefetch = 0;
  const Batch2D m = Batcher2D(clips, o).batch(0);
  CHECK(m23::testing::same_values(m.keypoints, mirror_points(b.keypoints)));
  CHECK(m23::testing::same_values(m.confidence, mirror_joint_values(b.confidence)));
  for (size_t i = 0; i < 3; ++i) CHECK(m.captions[i] == mirror_caption(b.captions[i]));
}

TEST_CASE("prefetch: in-order items, worker errors reach the consumer as m23::Error, clean shutdown") {
  std::atomic<int> made{0};
  {
    Prefetcher<int> p(
        [&](int64_t i) {
          ++made;
          if (i == 2) throw Error("bad item 2");
          if (i == 4) throw std::runtime_error("plain failure");
          if (i == 5) throw 42;
          return static_cast<int>(i * 10);
        },
        0, 2, 3);
    CHECK(p.next() == 0);
    CHECK(p.next() == 10);
    CHECK_ERROR(p.next(), "bad item 2", "");
    CHECK(p.next() == 30);
    CHECK_ERROR(p.next(), "prefetch worker", "plain failure");
    CHECK_ERROR(p.next(), "prefetch worker", "unknown exception");
    CHECK(p.next() == 60);
    CHECK(p.position() == 7);
  }  // destroyed with workers waiting for room: joins, no hang
  CHECK(made.load() <= 7 + 3);
  {
    Prefetcher<int> idle([](int64_t i) { return static_cast<int>(i); }, 5, 2, 2);
  }
  CHECK_ERROR(Prefetcher<int>([](int64_t) { return 0; }, 0, 0, 1), "Prefetcher", "must be >= 1");
}

TEST_CASE("batching: clips of min_clip_frames..min_frames train whole, shorter ones are left out") {
  std::vector<Clip3D> clips;
  clips.push_back(m23::testing::clip3d("long", 100, 30));
  clips.push_back(m23::testing::clip3d("short", 25, 30));  // < min_frames 40, >= min_clip_frames 16
  clips.push_back(m23::testing::clip3d("tiny", 10, 30));   // < 16: left out
  BatchOptions o;
  o.batch_size = 3;
  o.seed = 5;
  o.min_frames = 40;
  o.max_frames = 90;
  o.prefetch = 0;
  {
    const Batcher3D old(clips, o);  // min_clip_frames 0: min_frames, as before
    CHECK(old.clips() == 1);
    CHECK(old.dropped_short() == 2);
  }
  o.min_clip_frames = 16;
  const Batcher3D b(clips, o);
  CHECK(b.clips() == 2);
  CHECK(b.dropped_short() == 1);
  int shorts = 0;
  for (int i = 0; i < 8; ++i) {
    const Batch3D batch = b.batch(i);
    for (size_t k = 0; k < batch.names.size(); ++k) {
      if (batch.names[k] == "short") {
        ++shorts;
        CHECK(batch.lengths[k] == 25);  // whole
        CHECK(batch.starts[k] == 0);
      } else {
        CHECK(batch.names[k] == "long");
        CHECK(batch.lengths[k] >= 40);  // the long clip's crops are as before
        CHECK(batch.lengths[k] <= 90);
      }
    }
  }
  CHECK(shorts >= 8);      // every epoch of 2 clips visits it once: 24 samples, 12 epochs
  o.min_clip_frames = 41;  // above min_frames
  CHECK_THROWS_WITH_AS(Batcher3D(clips, o), doctest::Contains("min_clip_frames 41"), Error);
}
