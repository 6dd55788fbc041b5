#include "pipeline/evaluation.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "eval/metrics.h"
#include "eval/physics.h"
#include "geometry/humanml3d.h"
#include "geometry/resample.h"
#include "geometry/retarget.h"
#include "geometry/triangulation.h"
#include "pipeline/views.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "text/tokenize.h"

namespace m23::pipeline {
namespace {

// One item of one replication: which caption, and the ground-truth crop.
struct Draw {
  size_t item = 0, caption = 0;
  Tensor crop;  // (rows, 263)
};

std::vector<Draw> draw_replication(const std::vector<EvalItem>& items, const ProtocolOptions& o, int64_t unit,
                                   uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::vector<Draw> draws;
  for (size_t i = 0; i < items.size(); ++i) {
    if (o.all_captions) {
      for (size_t k = 0; k < items[i].tokens.size(); ++k) draws.push_back({i, k, {}});
    } else {
      const size_t k = std::min(items[i].tokens.size() - 1,
                                static_cast<size_t>(U(rng) * static_cast<double>(items[i].tokens.size())));
      draws.push_back({i, k, {}});
    }
  }
  std::shuffle(draws.begin(), draws.end(), rng);
  for (auto& d : draws) {
    const bool shorter = U(rng) < 1.0 / 3.0;
    d.crop = crop_features(items[d.item].features, o.max_rows, unit, shorter, U(rng));
  }
  return draws;
}

// The physics metrics (eval/physics.h) of motions at 20 fps: their own joints when given, else the
// joints recover_from_ric makes of their features.
void add_physics(eval::MethodResult& res, const std::vector<Tensor>& motions,
                 const std::vector<Tensor>& given) {
  std::vector<Tensor> joints = given;
  if (joints.empty())
    for (const Tensor& m : motions) joints.push_back(geometry::recover_from_ric(m.contiguous()));
  for (const auto& [key, value] : eval::physics_metrics(eval::set_physics(joints, 20.0))) res.add(key, value);
}

}  // namespace

Tensor views_round_trip(const Tensor& features, int views, uint64_t seed, geometry::HeightNorm height_norm,
                        geometry::FloorMode floor) {
  M23_CHECK(views >= 2, "views_round_trip: {} views (at least 2)", views);
  const Tensor j20 = geometry::recover_from_ric(features.contiguous());
  const Tensor j30 = geometry::resample_fps(j20, 20.0, 30.0).contiguous();
  const int64_t F = j30.size(0);
  data::Batch3D b;
  b.joints = j30.reshape({1, F, 22, 3});
  b.lengths = {F};
  b.mask = Tensor::ones({1, F});
  b.captions = {""};
  b.names = {"real"};
  b.starts = {0};
  b.mirrored = {0};
  Generator gen(seed);
  const ViewBatch vb = views_from_3d(b, views, gen);
  // (1, V, 44, F) -> (V, F, 22, 2), as sample_motions hands the views to the recovery.
  const Tensor v = vb.x0.select(0, 0).reshape({views, 22, 2, F}).permute({0, 3, 1, 2}).contiguous();
  geometry::RecoverOptions ro;
  ro.height_norm = height_norm;
  ro.floor = floor;
  const Tensor j = geometry::to_humanml3d_convention(
      geometry::recover_joints(v, vb.cameras[0], geometry::Projection::Orthographic, ro));
  return evaluator_features(j, 30.0);
}

std::vector<EvalItem> evaluation_items(const std::vector<data::Clip3D>& clips, int64_t min_rows) {
  std::vector<EvalItem> items;
  for (const auto& c : clips) {
    if (c.captions.empty()) continue;
    EvalItem it;
    it.name = c.name;
    it.features = evaluator_features(c.joints, c.fps);
    if (it.features.size(0) < min_rows) continue;
    for (const auto& cap : c.captions) {
      it.captions.push_back(cap.text);
      it.tokens.push_back(cap.tokens.empty() ? text::pos_tokens(cap.text) : cap.tokens);
    }
    items.push_back(std::move(it));
  }
  return items;
}

MotionSource model_source(const TrainedModel& model, const GenerateOptions& options,
                          const diffusion::ProgressFn& progress) {
  const double fps = model_fps(model);
  return [&model, options, progress, fps](const std::vector<std::string>& captions,
                                          const std::vector<int64_t>& rows, uint64_t seed) {
    std::vector<int64_t> frames;
    for (int64_t r : rows) {
      // rows + 1 frames at 20 fps give `rows` feature rows.
      frames.push_back(
          fps == 20.0 ? r + 1 : static_cast<int64_t>(std::ceil(static_cast<double>(r + 1) * fps / 20.0)));
    }
    GenerateOptions o = options;
    o.seed = seed;
    const std::vector<GeneratedMotion> m = generate_motions(model, captions, frames, o, progress);
    Motions out;
    out.features.reserve(m.size());
    out.joints.reserve(m.size());
    for (size_t i = 0; i < m.size(); ++i) {
      Tensor f = evaluator_features(m[i].joints, m[i].fps);
      out.features.push_back(f.size(0) > rows[i] ? f.slice(0, 0, rows[i]) : f);
      Tensor j = m[i].fps == 20.0 ? m[i].joints : geometry::resample_fps(m[i].joints, m[i].fps, 20.0);
      const int64_t keep = out.features.back().size(0) + 1;
      out.joints.push_back((j.size(0) > keep ? j.slice(0, 0, keep) : j).contiguous());
    }
    return out;
  };
}

eval::MethodResult evaluate(Evaluator& evaluator, const std::vector<EvalItem>& items,
                            const MotionSource* source, const ProtocolOptions& o, const std::string& name,
                            const std::function<void(const std::string&)>& log,
                            const RealTransform& real_transform) {
  M23_CHECK(o.replications >= 1, "evaluate: replications {} must be >= 1", o.replications);
  M23_CHECK(!items.empty(), "evaluate: no evaluation items");
  const int64_t unit = evaluator.net().config().unit_length;
  eval::MethodResult res;
  res.name = name;
  int64_t n_rows = 0, n_items = 0, div_times = 0;
  double gen_seconds = 0;
  M23_CHECK(o.shards >= 1 && o.shard >= 0 && o.shard < o.shards, "evaluate: shard {} of {}", o.shard,
            o.shards);
  for (int r = 0; r < o.replications; ++r) {
    if (r % o.shards != o.shard) continue;
    const uint64_t seed = o.seed * 1000003ULL + static_cast<uint64_t>(r);
    const std::vector<Draw> draws = draw_replication(items, o, unit, seed);
    const int64_t N = static_cast<int64_t>(draws.size());
    M23_CHECK(N >= o.batch,
              "evaluate: {} items are fewer than one R-Precision batch of {} (try all_captions)", N, o.batch);
    std::vector<std::string> tokens, captions;
    std::vector<Tensor> gt;
    std::vector<int64_t> rows;
    for (const auto& d : draws) {
      tokens.push_back(items[d.item].tokens[d.caption]);
      captions.push_back(items[d.item].captions[d.caption]);
      gt.push_back(d.crop);
      rows.push_back(d.crop.size(0));
    }
    std::vector<Tensor> motions, joints;
    const auto t0 = std::chrono::steady_clock::now();
    if (source) {
      Motions got = (*source)(captions, rows, seed);
      motions = std::move(got.features);
      joints = std::move(got.joints);
      M23_CHECK(static_cast<int64_t>(motions.size()) == N,
                "evaluate: the method returned {} motions for {} requests", motions.size(), N);
      M23_CHECK(joints.empty() || joints.size() == motions.size(),
                "evaluate: the method returned {} joint sequences for {} motions", joints.size(),
                motions.size());
    } else {
      // The real motions: another draw of the loader's crops for the same items.
      const std::vector<Draw> other = draw_replication(items, o, unit, seed ^ 0x5DEECE66DULL);
      std::vector<Tensor> by_item(items.size());
      for (const auto& d : other) by_item[d.item] = d.crop;
      for (size_t i = 0; i < draws.size(); ++i) {
        const Tensor& m = by_item[draws[i].item];
        if (!real_transform) {
          motions.push_back(m);
          continue;
        }
        Tensor t = real_transform(m, seed * 7919 + i);
        motions.push_back(t.size(0) > m.size(0) ? t.slice(0, 0, m.size(0)) : t);
      }
    }
    gen_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const Tensor te = evaluator.embed_texts(tokens);
    const Tensor me = evaluator.embed_features(motions);
    const Tensor ge = evaluator.embed_features(gt);
    const eval::MatchingScores ms = eval::matching_scores(te, me, o.batch, 3);
    res.add("top1", ms.r_precision[0]);
    res.add("top2", ms.r_precision[1]);
    res.add("top3", ms.r_precision[2]);
    res.add("mm_dist", ms.mm_dist);
    res.add("fid", eval::fid(me, ge));
    Generator g(seed + 17);
    const int64_t times = std::min(o.diversity_times, N);
    res.add("diversity", eval::diversity(me, g, times));
    add_physics(res, motions, joints);
    n_rows = ms.rows;
    n_items = N;
    div_times = times;
    if (o.mm_texts > 0) {
      M23_CHECK(o.mm_gens >= o.mm_times && o.mm_times >= 1,
                "evaluate: MultiModality needs gens {} >= times {} >= 1", o.mm_gens, o.mm_times);
      const int64_t T = std::min<int64_t>(o.mm_texts, N);
      std::vector<Tensor> mm;
      if (source) {
        std::vector<std::string> c;
        std::vector<int64_t> rr;
        for (int64_t i = 0; i < T; ++i)
          for (int64_t k = 0; k < o.mm_gens; ++k) {
            c.push_back(captions[static_cast<size_t>(i)]);
            rr.push_back(rows[static_cast<size_t>(i)]);
          }
        mm = (*source)(c, rr, seed + 7777).features;
      } else {
        // Real motions have one "generation" per text: repeated crops of the same clip.
        for (int64_t i = 0; i < T; ++i)
          for (int64_t k = 0; k < o.mm_gens; ++k) {
            std::mt19937_64 rng(seed + static_cast<uint64_t>(i * 131 + k));
            std::uniform_real_distribution<double> U(0.0, 1.0);
            const bool shorter = U(rng) < 1.0 / 3.0;
            mm.push_back(crop_features(items[draws[static_cast<size_t>(i)].item].features, o.max_rows, unit,
                                       shorter, U(rng)));
          }
      }
      const Tensor e = evaluator.embed_features(mm);
      Generator gm(seed + 29);
      res.add("multimodality", eval::multimodality(e.reshape({T, o.mm_gens, e.size(1)}), gm, o.mm_times));
    }
    if (log) {
      std::string line = fmt::format("{} replication {}/{}: {} items ({} in whole batches)", name, r + 1,
                                     o.replications, N, ms.rows);
      for (const auto& [k, v] : res.values) line += fmt::format(", {} {:.3f}", k, v.back());
      log(line);
    }
  }
  res.metadata["clips"] = static_cast<int64_t>(items.size());
  res.metadata["items_per_replication"] = n_items;
  res.metadata["rows_in_batches"] = n_rows;
  res.metadata["replications"] = o.replications;
  res.metadata["all_captions"] = o.all_captions;
  res.metadata["diversity_times"] = div_times;
  if (o.mm_texts > 0)
    res.metadata["multimodality"] =
        fmt::format("{} texts x {} generations, {} pairs", o.mm_texts, o.mm_gens, o.mm_times);
  res.metadata["generation_seconds"] = gen_seconds;
  return res;
}

}  // namespace m23::pipeline
