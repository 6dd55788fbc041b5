#pragma once
// The HumanML3D evaluation protocol (SPEC §8; Guo et al. 2022's eval_t2m, MDM's eval_humanml) on a
// 3D dataset's split, with our evaluator (pipeline/evaluator.h) and metrics (eval/metrics.h).
//
// One replication r (seed + r):
//   1. the items (one per clip with a caption chosen at random, or one per (clip, caption) with
//      all_captions) in a random order — the evaluation loader's shuffle;
//   2. each item's ground-truth features cropped as the loader crops (Text2MotionDatasetV2: at most
//      196 rows, rounded down to a multiple of 4, one unit less with probability 1/3, random start);
//   3. the method draws one motion per item with the item's caption and the crop's length (the
//      generated motion's features get the same number of rows; the real "method" is the crop);
//   4. embeddings of the captions, the generated motions and the ground-truth crops; then
//      R-Precision top-1..3 and MM Dist (batches of 32 in that order, the last partial batch
//      dropped), FID (generated vs ground-truth embeddings), Diversity (diversity_times random
//      pairs of generated motions) and, with mm_texts > 0, MultiModality (mm_texts items x mm_gens
//      generations, mm_times pairs each);
//   5. the physics metrics (eval/physics.h: skating, penetration, floating, jerk, bone lengths,
//      first-frame feet height) of the method's motions, on the joints recover_from_ric makes of
//      their features, at 20 fps. The features themselves shape two of them: joints_to_features
//      retargets every motion to the reference skeleton (uniform_skeleton) and puts each clip's
//      lowest point over all frames on the floor, so bone_cv stays at round-off (~1e-6) and
//      penetration at 0 for every method; skating, floating, jerk and the first frame's feet
//      height are what tell methods apart.
// The result is one MethodResult with a value per replication of every metric (eval/report.h).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "data/layout.h"
#include "diffusion/sampler.h"
#include "eval/report.h"
#include "pipeline/evaluator.h"
#include "pipeline/generate.h"

namespace m23::pipeline {

struct EvalItem {
  std::string name;                   // the clip
  Tensor features;                    // (L, 263) raw ground-truth features at 20 fps
  std::vector<std::string> tokens;    // its captions' token fields
  std::vector<std::string> captions;  // and texts (what a model is conditioned on)
};

// The clips of a split as evaluation items: clips without captions or with fewer than
// min_rows feature rows are left out (the original loaders skip clips under 40 frames).
std::vector<EvalItem> evaluation_items(const std::vector<data::Clip3D>& clips, int64_t min_rows = 40);

struct ProtocolOptions {
  int replications = 3;
  bool all_captions = false;  // one item per (clip, caption) instead of one random caption per clip
  int64_t batch = 32;         // R-Precision / MM Dist batch
  int64_t max_rows = 196;     // the loaders' max_motion_length
  int64_t diversity_times = 300;
  int64_t mm_texts = 0, mm_gens = 10, mm_times = 5;  // MultiModality (off when mm_texts = 0)
  uint64_t seed = 0;
  // Data-parallel (m23-eval under mpirun): replication r runs where r % shards == shard; each
  // replication's draws depend on its own seed only, so the shards' replications are those of one
  // process (the caller gathers them: merge_replication_shards).
  int shard = 0, shards = 1;
};

// What a method draws: the raw features of N motions (each with at least unit_length rows; more
// rows than asked are cropped) and, when the method has them, the motions' joints themselves,
// (rows + 1, 22, 3) at 20 fps in HumanML3D conventions, which the physics metrics read: features
// are computed on the reference skeleton, so the bone lengths of the joints a method made are not
// in them. Without joints (a list of features converts implicitly) the physics metrics read the
// joints recover_from_ric makes of the features.
struct Motions {
  std::vector<Tensor> features;
  std::vector<Tensor> joints;  // empty or one per motion
  Motions() = default;
  Motions(std::vector<Tensor> f) : features(std::move(f)) {}  // NOLINT(google-explicit-constructor)
};

// A method: captions (N) and feature-row counts (N, at 20 fps) -> N motions, drawn with `seed`.
using MotionSource = std::function<Motions(const std::vector<std::string>& captions,
                                           const std::vector<int64_t>& rows, uint64_t seed)>;

// The motions of a trained model (any stage: pipeline/generate.h), turned into features: a model at
// 30 fps draws ceil(1.5 (rows + 1)) frames, resampled to 20 fps; with their joints at 20 fps.
MotionSource model_source(const TrainedModel& model, const GenerateOptions& options,
                          const diffusion::ProgressFn& progress = {});

// A real motion's features (rows, 263) seen by the multi-view stage's V cameras and recovered in 3D
// as a sample is (pipeline/sample.h: triangulation, next-root integration, optionally the per-frame
// height normalisation and floor rule, geometry/triangulation.h, HumanML3D conventions), at 30 fps
// and back to 20: what the representation and the recovery alone cost, without a model.
// -> (rows', 263).
Tensor views_round_trip(const Tensor& features, int views, uint64_t seed,
                        geometry::HeightNorm height_norm = geometry::HeightNorm::Frame,
                        geometry::FloorMode floor = geometry::FloorMode::None);

using RealTransform = std::function<Tensor(const Tensor& features, uint64_t seed)>;

// `source` null: the real motions (the ground-truth crops of another draw of the loader, so that
// the real row's FID measures the crop randomness, as the original's), each passed through
// `real_transform` when given (e.g. views_round_trip).
eval::MethodResult evaluate(Evaluator& evaluator, const std::vector<EvalItem>& items,
                            const MotionSource* source, const ProtocolOptions& options,
                            const std::string& name, const std::function<void(const std::string&)>& log = {},
                            const RealTransform& real_transform = {});

}  // namespace m23::pipeline
