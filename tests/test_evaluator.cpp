// pipeline/evaluator.h and pipeline/evaluation.h: the T2M evaluator's inputs, training, checkpoint,
// and the evaluation protocol on constructed cases (real vs real, mismatched and frozen motions).
#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

#include "eval/metrics.h"
#include "geometry/humanml3d.h"
#include "geometry/resample.h"
#include "pipeline/evaluation.h"
#include "pipeline/evaluator.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tests/pipeline_test_util.h"

using namespace m23;
using namespace m23::pipeline;
namespace fs = std::filesystem;

namespace {

EvaluatorConfig tiny_evaluator(int64_t batch) {
  EvaluatorConfig c;
  c.size = "tiny";
  c.batch = batch;
  c.min_frames = 24;
  c.max_frames = 60;
  c.lr = 3e-3;
  c.seed = 3;
  return c;
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("m23_test_evaluator_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// One tiny evaluator trained on procedural clips, shared by the protocol tests.
struct Trained {
  std::vector<data::Clip3D> clips = m23::testing::procedural_clips(48, 5);
  std::unique_ptr<EvaluatorTrainer> trainer;
  std::vector<double> losses;
  Trained() {
    trainer = std::make_unique<EvaluatorTrainer>(tiny_evaluator(16), clips);
    for (int i = 0; i < 300; ++i) losses.push_back(trainer->step().loss);
    trainer->evaluator().train(false);
  }
};

Trained& trained() {
  static Trained t;
  return t;
}

double mean_of(const std::vector<double>& v, size_t first, size_t n) {
  double s = 0;
  for (size_t i = first; i < first + n; ++i) s += v[i];
  return s / static_cast<double>(n);
}

}  // namespace

TEST_CASE("crop_features: the evaluation loader's lengths and starts") {
  Tensor f = Tensor::arange(0.0f, 50.0f * 263.0f).reshape({50, 263});
  Tensor a = crop_features(f, 196, 4, false, 0.0);
  CHECK(a.size(0) == 48);
  CHECK(a.data()[0] == 0.0f);
  Tensor b = crop_features(f, 196, 4, true, 0.999);
  CHECK(b.size(0) == 44);
  CHECK(b.contiguous().data()[0] == doctest::Approx(6.0 * 263));  // start L - len = 6
  Tensor c = crop_features(f, 20, 4, false, 0.5);
  CHECK(c.size(0) == 20);
  CHECK_THROWS_AS(crop_features(f.slice(0, 0, 3), 196, 4, false, 0.0), Error);
}

TEST_CASE("evaluator: features of 30 fps joints are those of the 20 fps resampling; bad input is an error") {
  const auto clips = m23::testing::procedural_clips(1, 2);
  const Tensor j = geometry::to_tensor(clips[0].joints);
  const Tensor f = evaluator_features(j, 20.0);
  CHECK(f.size(0) == j.size(0) - 1);
  CHECK(f.size(1) == 263);
  CHECK_THROWS_WITH_AS(evaluator_features(Tensor::zeros({5, 21, 3}), 20.0), doctest::Contains("(F, 22, 3)"),
                       Error);
  CHECK_THROWS_AS(evaluator_features(j.slice(0, 0, 1), 30.0), Error);
}

TEST_CASE("evaluator training: the contrastive loss falls and matching beats chance") {
  Trained& t = trained();
  const double first = mean_of(t.losses, 0, 20), last = mean_of(t.losses, t.losses.size() - 20, 20);
  MESSAGE("evaluator loss first 20 steps " << first << ", last 20 " << last);
  CHECK(last < 0.7 * first);
  CHECK(t.trainer->clips_used() == 48);
  CHECK(t.trainer->evaluator().vocabulary().size() > 10);
}

TEST_CASE("evaluator checkpoint: save, load, identical embeddings; errors on a truncated file") {
  Trained& t = trained();
  Evaluator& ev = t.trainer->evaluator();
  const fs::path d = temp_dir("ckpt");
  t.trainer->save(d / "e.safetensors");
  auto back = Evaluator::load(d / "e.safetensors");
  const auto items = evaluation_items(t.clips, 4);
  std::vector<std::string> tokens;
  std::vector<Tensor> feats;
  for (size_t i = 0; i < 5; ++i) tokens.push_back(items[i].tokens[0]), feats.push_back(items[i].features);
  const Tensor a = ev.embed_texts(tokens), b = back->embed_texts(tokens);
  const Tensor c = ev.embed_features(feats), e = back->embed_features(feats);
  for (int64_t i = 0; i < a.numel(); ++i) CHECK(a.data()[i] == b.data()[i]);
  for (int64_t i = 0; i < c.numel(); ++i) CHECK(c.data()[i] == e.data()[i]);
  CHECK(back->config().size == "tiny");
  // An unknown word is encoded as <unk>: finite, and the same as another unknown word.
  const Tensor u1 = back->embed_texts({"a/DET zzzq/NOUN"}), u2 = back->embed_texts({"a/DET qqqz/NOUN"});
  for (int64_t i = 0; i < u1.numel(); ++i) CHECK(u1.data()[i] == u2.data()[i]);
  // Truncated: an error naming the file, nothing loaded.
  const auto size = fs::file_size(d / "e.safetensors");
  fs::copy_file(d / "e.safetensors", d / "t.safetensors");
  fs::resize_file(d / "t.safetensors", size / 2);
  CHECK_THROWS_WITH_AS(Evaluator::load(d / "t.safetensors"), doctest::Contains("t.safetensors"), Error);
  CHECK_THROWS_WITH_AS(Evaluator::load(d / "none.safetensors"), doctest::Contains("no such file"), Error);
  // Not finite features: an error naming the motion.
  Tensor bad = feats[0].clone();
  bad.data()[10] = std::nanf("");
  CHECK_THROWS_WITH_AS(back->embed_features({feats[1], bad}), doctest::Contains("motion 1"), Error);
  fs::remove_all(d);
}

TEST_CASE("evaluation protocol: real vs real, mismatched motions, frozen motions") {
  Trained& t = trained();
  Evaluator& ev = t.trainer->evaluator();
  const auto items = evaluation_items(t.clips, 4);
  REQUIRE(items.size() == 48);
  ProtocolOptions o;
  o.replications = 3;
  o.batch = 16;
  o.max_rows = 60;
  o.diversity_times = 40;
  o.mm_texts = 8;
  o.mm_gens = 4;
  o.mm_times = 3;
  o.seed = 1;
  const eval::MethodResult real = evaluate(ev, items, nullptr, o, "Real");
  REQUIRE(real.values.at("top3").size() == 3);

  // The item a caption belongs to (the last with it).
  auto item_of = [&](const std::string& caption) {
    size_t k = 0;
    for (size_t j = 0; j < items.size(); ++j)
      for (const auto& c : items[j].captions)
        if (c == caption) k = j;
    return k;
  };
  // Mismatched: every caption gets another clip's (real) motion.
  MotionSource mismatched = [&](const std::vector<std::string>& captions, const std::vector<int64_t>& rows,
                                uint64_t) {
    std::vector<Tensor> out;
    for (size_t i = 0; i < captions.size(); ++i) {
      // The clip whose captions do not include this one, at a fixed offset.
      const size_t k = item_of(captions[i]);
      const Tensor& f = items[(k + items.size() / 2) % items.size()].features;
      out.push_back(f.slice(0, 0, std::min(rows[i], f.size(0))));
    }
    return out;
  };
  // Frozen: the first frame's features repeated (no motion at all).
  MotionSource frozen = [&](const std::vector<std::string>& captions, const std::vector<int64_t>& rows,
                            uint64_t) {
    std::vector<Tensor> out;
    for (size_t i = 0; i < captions.size(); ++i) {
      Tensor f = items[0].features.slice(0, 0, 1).contiguous();
      std::vector<Tensor> reps(static_cast<size_t>(rows[i]), f);
      out.push_back(concat(reps, 0));
    }
    return out;
  };
  const eval::MethodResult mis = evaluate(ev, items, &mismatched, o, "mismatched");
  const eval::MethodResult fro = evaluate(ev, items, &frozen, o, "frozen");
  auto m = [](const eval::MethodResult& r, const char* k) {
    const auto& v = r.values.at(k);
    double s = 0;
    for (double x : v) s += x;
    return s / static_cast<double>(v.size());
  };
  MESSAGE("real top1 " << m(real, "top1") << " top3 " << m(real, "top3") << " fid " << m(real, "fid")
                       << " mm " << m(real, "mm_dist") << " div " << m(real, "diversity") << " mmod "
                       << m(real, "multimodality"));
  MESSAGE("mismatched top3 " << m(mis, "top3") << " fid " << m(mis, "fid") << " mm " << m(mis, "mm_dist"));
  MESSAGE("frozen top3 " << m(fro, "top3") << " fid " << m(fro, "fid") << " div " << m(fro, "diversity"));
  const double chance3 = 3.0 / 16.0;
  CHECK(m(real, "top3") > 2.5 * chance3);  // far above chance
  CHECK(m(real, "top3") > m(mis, "top3") + 0.2);
  CHECK(m(real, "mm_dist") < m(mis, "mm_dist"));
  CHECK(m(real, "fid") < 0.2 * m(fro, "fid"));  // real vs real: FID near 0 on this scale
  // One pose held: its embeddings differ only by the motion lengths.
  CHECK(m(fro, "diversity") < 0.02 * m(real, "diversity"));
  CHECK(m(fro, "multimodality") < 1e-3);
  CHECK(m(real, "diversity") > 0.1);
  // The physics metrics (eval/physics.h), one value per replication for the real row and every
  // method. HumanML3D puts each clip's lowest joint on the floor, so no real crop penetrates it, and
  // recover_from_ric keeps the reference skeleton's bone lengths.
  for (const char* k : {"skating", "penetration", "floating", "floating_share", "jerk", "bone_cv",
                        "bone_cv_max", "first_feet_height", "backward", "mirrored"}) {
    CHECK_MESSAGE(real.values.at(k).size() == 3, k);
    CHECK_MESSAGE(mis.values.at(k).size() == 3, k);
  }
  MESSAGE("real skating " << m(real, "skating") << " penetration " << m(real, "penetration") << " floating "
                          << m(real, "floating") << " share " << m(real, "floating_share") << " jerk "
                          << m(real, "jerk") << " bone cv " << m(real, "bone_cv") << " max "
                          << m(real, "bone_cv_max") << " first feet " << m(real, "first_feet_height")
                          << " backward " << m(real, "backward") << " mirrored " << m(real, "mirrored"));
  CHECK(m(real, "penetration") < 1e-4);
  CHECK(m(real, "bone_cv_max") < 1e-3);
  CHECK(m(real, "jerk") > 0.1);
  CHECK(m(real, "first_feet_height") > -1e-4);
  CHECK(m(real, "floating_share") < 1.0);
  CHECK(m(real, "mirrored") == 0.0);  // the procedural bodies are built the right way round
  // The matching clips lifted 1 m (the root height and every joint's y feature): the metrics are
  // of the method's motions, all of them floating, no foot near the floor.
  MotionSource lifted = [&](const std::vector<std::string>& captions, const std::vector<int64_t>& rows,
                            uint64_t) {
    std::vector<Tensor> out;
    for (size_t i = 0; i < captions.size(); ++i) {
      const Tensor& f = items[item_of(captions[i])].features;
      Tensor g = f.slice(0, 0, std::min(rows[i], f.size(0))).clone();
      for (int64_t row = 0; row < g.size(0); ++row) {
        g.data()[row * 263 + geometry::hml::kRootY] += 1.0f;
        for (int j = 0; j < 21; ++j) g.data()[row * 263 + geometry::hml::kRic + j * 3 + 1] += 1.0f;
      }
      out.push_back(g);
    }
    return out;
  };
  const eval::MethodResult up = evaluate(ev, items, &lifted, o, "lifted");
  CHECK(m(up, "floating_share") == 1.0);
  CHECK(m(up, "skating") == 0.0);
  CHECK(m(up, "penetration") == 0.0);
  CHECK(m(up, "floating") > 0.999);  // the lowest joint was at y >= 0, now at y >= 1
  CHECK(m(up, "floating") < 1.5);
  CHECK(m(up, "first_feet_height") > 1.0);
  // A method that returns its joints: the physics metrics read them, not the features. The same
  // features as the lifted method, with joints whose forearms stretch by 20% in every other frame.
  MotionSource stretched = [&](const std::vector<std::string>& captions, const std::vector<int64_t>& rows,
                               uint64_t seed) {
    Motions mo = lifted(captions, rows, seed);
    for (const Tensor& f : mo.features) {
      Tensor j = geometry::recover_from_ric(f.contiguous()).clone();
      for (int64_t fr = 0; fr < j.size(0); fr += 2)
        for (int e : {18, 19})  // the elbows' children: the wrists, 20% further out
          for (int a = 0; a < 3; ++a) {
            float* w = j.data() + (fr * 22 + e + 2) * 3 + a;
            const float el = j.data()[(fr * 22 + e) * 3 + a];
            *w = el + 1.2f * (*w - el);
          }
      mo.joints.push_back(j);
    }
    return mo;
  };
  const eval::MethodResult st = evaluate(ev, items, &stretched, o, "stretched");
  CHECK(st.values.at("fid") == up.values.at("fid"));  // the same features
  CHECK(m(up, "bone_cv_max") < 1e-3);
  CHECK(m(st, "bone_cv_max") > 0.05);  // a forearm alternating 1.0 / 1.2 of its length: cv 0.1 / 1.1
  CHECK(m(st, "bone_cv_max") < 0.1);
  // Deterministic under the seed.
  const eval::MethodResult again = evaluate(ev, items, nullptr, o, "Real");
  CHECK(again.values.at("fid") == real.values.at("fid"));
  CHECK(again.values.at("top1") == real.values.at("top1"));
  // Too few items for a batch: a clear error.
  ProtocolOptions big = o;
  big.batch = 64;
  CHECK_THROWS_WITH_AS(evaluate(ev, items, nullptr, big, "Real"),
                       doctest::Contains("fewer than one R-Precision batch"), Error);
}

TEST_CASE("views_round_trip: a real motion seen by 4 cameras and recovered keeps its features") {
  const auto clips = m23::testing::procedural_clips(2, 9);
  for (const auto& c : clips) {
    const Tensor f = evaluator_features(c.joints, c.fps);
    for (geometry::HeightNorm hn :
         {geometry::HeightNorm::None, geometry::HeightNorm::Frame, geometry::HeightNorm::Clip}) {
      const Tensor r = views_round_trip(f, 4, 3, hn);
      CAPTURE(geometry::height_norm_name(hn));
      // rows + 1 frames at 20 fps -> 30 fps (the views lose the last frame, which has no next root)
      // -> 20 fps: at most 2 rows fewer.
      CHECK(r.size(0) >= f.size(0) - 2);
      CHECK(r.size(0) <= f.size(0));
      // The views and the triangulation lose nothing: against the same motion only resampled
      // 20 -> 30 -> 20 fps (what the round trip does besides), the root-relative joint positions (ric)
      // and the root height agree to 0.01 mm (measured: <= 6e-7 m). The resampling itself moves them
      // by a few cm (measured mean |d ric|: walk 0.7 cm, jog 3.6 cm): it keeps both end frames, so
      // 59 rows come back as 57 spread over the same span, a time warp that a jog's fast limbs show
      // most (issue 18's frame-rate item; geometry/resample.h).
      const Tensor rs = evaluator_features(
          geometry::resample_fps(geometry::recover_from_ric(f.contiguous()), 20.0, 30.0).contiguous(), 30.0);
      REQUIRE(rs.size(0) == r.size(0));
      const int64_t n = std::min(r.size(0), f.size(0));
      double ric = 0, height = 0, ric_views = 0, height_views = 0;
      for (int64_t t = 0; t < n; ++t) {
        for (int k = geometry::hml::kRic; k < geometry::hml::kRot; ++k) {
          ric += std::abs(r.data()[t * 263 + k] - f.data()[t * 263 + k]);
          ric_views = std::max<double>(ric_views, std::abs(r.data()[t * 263 + k] - rs.data()[t * 263 + k]));
        }
        const int64_t y = t * 263 + geometry::hml::kRootY;
        height += std::abs(r.data()[y] - f.data()[y]);
        height_views = std::max<double>(height_views, std::abs(r.data()[y] - rs.data()[y]));
      }
      ric /= static_cast<double>(n * (geometry::hml::kRot - geometry::hml::kRic));
      height /= static_cast<double>(n);
      MESSAGE(c.name << " height norm " << std::string(geometry::height_norm_name(hn)) << ": mean |d ric| "
                     << ric << " m, |d root y| " << height << " m; against the resampled motion: max |d ric| "
                     << ric_views << " m, max |d root y| " << height_views << " m");
      // Per-frame height normalisation rescales each frame to its standing height, which a jog's
      // bent frames are not (measured: max 1.8 mm); one scale per clip or none leave it exact.
      const double tol = hn == geometry::HeightNorm::Frame ? 5e-3 : 1e-5;
      CHECK(ric_views < tol);
      CHECK(height_views < tol);
      CHECK(ric < 0.05);  // the resampling's share, bounded as measured
      CHECK(height < 0.05);
    }
  }
  CHECK_THROWS_AS(views_round_trip(Tensor::zeros({10, 263}), 1, 0), Error);
}
