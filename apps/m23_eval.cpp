// m23-eval: the HumanML3D metrics (SPEC §8) of a model, or of the real motions, on a 3D dataset's
// split, with a T2M evaluator trained by `m23-train --stage evaluator`; and the physics metrics of
// eval/physics.h (skating, penetration, floating, jerk, bone lengths) of the same motions.
//   m23-eval --evaluator runs/eval/evaluator.safetensors --data DIR --split test --real -o table.json
//   m23-eval --evaluator E --data DIR --checkpoint runs/mv/checkpoint.safetensors --name M23 -o table.json
//   m23-eval --merge a.json b.json -o table.json --markdown table.md
//   m23-eval --pose-test jumping_jacks --motions out/     (eval/pose_tests.h: the share passing)
//   m23-eval --gait --motions out/                         (speed, step length, cadence)
// A results file given with -o that exists gets the method added (a method of the same name is
// replaced), so one file collects a whole table; it is written atomically, and a failed run leaves
// it as it was. Every replication draws new captions, crops and samples (mean ± 1.96·std/√reps).
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli_checks.h"
#include "apps/eval/motion_checks.h"
#include "apps/progress.h"
#include "apps/sampling_flags.h"
#include "apps/tool_main_mpi.h"
#include "data/layout.h"
#include "dist/dist.h"
#include "eval/report.h"
#include "pipeline/evaluation.h"
#include "pipeline/generate.h"
#include "pipeline/trained_model.h"
#include "tensor/error.h"
#include "tensor/io_common.h"
#include "tensor/threads.h"

namespace {

using namespace m23;
namespace fs = std::filesystem;

struct Args {
  std::string evaluator, data, split = "test", checkpoint, name, note, out, markdown;
  std::vector<std::string> merge;
  bool real = false, no_height_norm = false, skeleton_fit = false;
  int through_views = 0;
  apps::SamplingFlags flags;  // --through-views uses its --height-norm and --floor too
  int64_t batch = 32;
  int threads = 0;
  pipeline::ProtocolOptions protocol;
  apps::MotionCheckArgs checks;
};

void write_outputs(const eval::ResultsTable& table, const Args& a) {
  if (!a.out.empty()) {
    if (fs::path(a.out).has_parent_path()) fs::create_directories(fs::path(a.out).parent_path());
    eval::write_results_json(table, a.out);
  }
  const std::string md = eval::to_markdown(table);
  if (!a.markdown.empty()) write_text_atomic(a.markdown, md, "m23-eval");
  std::fputs(md.c_str(), stdout);
}

int run(int argc, char** argv) {
  Args a;
  CLI::App app{
      "m23-eval: the HumanML3D evaluation (SPEC §8: R-Precision top-1/2/3 in batches of 32, FID, MM Dist, "
      "Diversity, MultiModality; and physics: foot skating, penetration, floating, jerk, bone lengths, "
      "first-frame feet height; mean ± 95% interval over replications) of a trained model (any m23-train "
      "stage: 2d with the consistency block = MAS, mv = Motion-2-to-3, mdm3d = MDM) or of the real motions, "
      "on "
      "a 3D dataset's split, with an evaluator from m23-train --stage evaluator. Writes a results table as "
      "JSON (-o; an existing file gets the method added or replaced) and Markdown (--markdown, and stdout)."};
  app.add_option(
      "--evaluator", a.evaluator,
      "evaluator checkpoint (m23-train --stage evaluator), or t2m:DIR, the published T2M evaluator's "
      "files (DIR/finest.tar, DIR/glove/our_vab_*, DIR/meta/mean.npy and std.npy; README: Using the "
      "published weights)");
  app.add_option("--data", a.data, "3D dataset directory (HumanML3D layout) with the captions");
  app.add_option("--split", a.split, "split to evaluate on")->capture_default_str();
  app.add_option("--checkpoint", a.checkpoint, "the model to evaluate (m23-train checkpoint or export)");
  app.add_flag("--real", a.real, "evaluate the dataset's own motions (the 'Real' row)");
  app.add_option("--through-views", a.through_views,
                 "with --real: each real motion seen by the multi-view stage's V cameras and recovered in 3D "
                 "as a sample is (no model): what the 2D representation and the recovery cost")
      ->check(CLI::Range(2, 16));
  app.add_flag("--no-height-normalization", a.no_height_norm, "the same as --height-norm none");
  app.add_flag("--skeleton-fit", a.skeleton_fit,
               "--checkpoint: evaluate the motions fitted to one skeleton with fixed bone lengths "
               "(geometry/skeleton_fit.h, what m23-sample writes by default) instead of the raw recovery");
  app.add_option("--name", a.name, "method name in the table (default: Real, or the checkpoint's stage)");
  app.add_option("--note", a.note, "a note shown after the name");
  a.flags.declare(app);
  app.add_option("--batch", a.batch, "samples per denoiser batch")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option("--replications", a.protocol.replications, "replications (the paper: 20)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_flag("--all-captions", a.protocol.all_captions,
               "one item per (clip, caption) instead of one random caption per clip (small splits)");
  app.add_option("--diversity-times", a.protocol.diversity_times, "Diversity pairs (at most the items)")
      ->capture_default_str()
      ->check(m23::apps::kPositive);
  app.add_option("--mm-texts", a.protocol.mm_texts, "MultiModality texts (0: not computed; the paper: 100)")
      ->capture_default_str()
      ->check(m23::apps::kNonNegative);
  app.add_option("--mm-gens", a.protocol.mm_gens, "MultiModality generations per text (the paper: 30)")
      ->capture_default_str()
      ->check(m23::apps::kPositive);
  app.add_option("--mm-times", a.protocol.mm_times, "MultiModality pairs per text (the paper: 10)")
      ->capture_default_str()
      ->check(m23::apps::kPositive);
  app.add_option("--seed", a.protocol.seed, "seed of the captions, crops, order and samples")
      ->capture_default_str();
  app.add_option("-o,--output", a.out, "results JSON (added to when it exists)");
  app.add_option("--markdown", a.markdown, "also write the whole table as Markdown here");
  app.add_option("--merge", a.merge, "instead of evaluating: merge these results files into -o / --markdown")
      ->expected(1, -1);
  app.add_option(
      "--pose-test", a.checks.pose_test,
      "instead of evaluating: the pose test of an action (jumping_jacks, squat, pushup, situp, "
      "golf_swing, tennis_serve; eval/pose_tests.h says what each checks) on --motions; prints each "
      "motion's verdict and the share passing with its 95% interval (-o: JSON)");
  app.add_flag("--gait", a.checks.gait,
               "instead of evaluating: speed, step length and cadence of the walks in --motions (-o: JSON)");
  app.add_option("--motions", a.checks.motions,
                 "with --pose-test/--gait: .npy joint files or directories of them (a directory's "
                 "NAME.views.npy, m23-sample's 2D views, are left out)")
      ->expected(1, -1);
  app.add_option("--fps", a.checks.fps,
                 "with --pose-test/--gait: the motions' frame rate (default: each NAME.json's, as m23-sample "
                 "writes)");
  app.add_option("--threads", a.threads, "OpenMP threads (default: M23_THREADS or the cores)")
      ->check(CLI::Range(1, 1024));
  apps::require_finite_numbers(app);
  CLI11_PARSE(app, argc, argv);
  a.flags.check();
  M23_CHECK(a.flags.views >= 2,
            "--views {}: m23-eval measures 3D motions, which need at least 2 views (one view alone is "
            "m23-sample --views 1)",
            a.flags.views);
  if (a.threads > 0) set_num_threads(a.threads);

  if (!a.checks.pose_test.empty() || a.checks.gait) {
    a.checks.out = a.out;
    return apps::run_motion_checks(a.checks);
  }
  M23_CHECK(a.checks.motions.empty(), "--motions is for --pose-test or --gait");
  if (!a.merge.empty()) {
    M23_CHECK(!a.out.empty() || !a.markdown.empty(), "--merge needs -o and/or --markdown");
    eval::ResultsTable table;
    for (const auto& f : a.merge) eval::merge_results(table, eval::read_results_json(f));
    write_outputs(table, a);
    return 0;
  }
  // Every check before any work.
  M23_CHECK(!a.evaluator.empty(), "--evaluator is required (m23-train --stage evaluator writes one)");
  M23_CHECK(!a.data.empty(), "--data is required");
  M23_CHECK(a.real != !a.checkpoint.empty(), "give exactly one of --checkpoint and --real");
  M23_CHECK(a.through_views == 0 || a.real, "--through-views is for --real");
  M23_CHECK(!a.no_height_norm || !app.count("--height-norm") || a.flags.height_norm == "none",
            "--no-height-normalization contradicts --height-norm {}", a.flags.height_norm);
  if (a.no_height_norm) a.flags.height_norm = "none";
  M23_CHECK(fs::is_directory(a.data), "--data {}: no such directory", a.data);
  M23_CHECK(a.checkpoint.empty() || fs::is_regular_file(a.checkpoint), "--checkpoint {}: no such file",
            a.checkpoint);
  M23_CHECK(a.protocol.mm_texts == 0 || a.protocol.mm_gens >= a.protocol.mm_times,
            "--mm-gens {} must be >= --mm-times {}", a.protocol.mm_gens, a.protocol.mm_times);
  eval::ResultsTable table;
  if (!a.out.empty() && fs::exists(a.out)) table = eval::read_results_json(a.out);  // malformed: error now
  auto ev = pipeline::Evaluator::open(a.evaluator);
  const auto clips = data::read_clips3d(a.data, a.split);
  const auto items = pipeline::evaluation_items(clips, ev->net().config().unit_length);
  M23_CHECK(!items.empty(), "--data {}: split '{}' has no clips with captions", a.data, a.split);
  // Under mpirun the replications are shared out over the ranks (replication r on rank r mod N) and
  // rank 0 gathers them: the table is the one one process writes.
  const dist::World& world = dist::World::get();
  M23_CHECK(world.size() <= a.protocol.replications,
            "m23-eval: {} ranks for {} replications: at most one rank per replication", world.size(),
            a.protocol.replications);
  a.protocol.shard = world.rank();
  a.protocol.shards = world.size();
  if (world.is_root())
    std::fprintf(stderr, "m23-eval: %zu clips of %s (%s), %d replications%s, evaluator %s\n", items.size(),
                 a.data.c_str(), a.split.c_str(), a.protocol.replications,
                 world.size() > 1 ? fmt::format(" over {} ranks", world.size()).c_str() : "",
                 a.evaluator.c_str());

  std::optional<pipeline::TrainedModel> model;
  pipeline::MotionSource source;
  nlohmann::json meta = nlohmann::json::object();
  std::string name = a.name;
  if (!a.real) {
    model = pipeline::load_trained(a.checkpoint, !a.flags.raw_weights, a.flags.text);
    pipeline::GenerateOptions g;
    a.flags.fill(g);
    g.skeleton_fit = a.skeleton_fit;
    g.batch = a.batch;
    source = pipeline::model_source(*model, g);
    if (name.empty()) name = to_string(model->config.stage);
    meta["checkpoint"] = fs::absolute(a.checkpoint).lexically_normal().string();
    meta["stage"] = to_string(model->config.stage);
    meta["model"] = model->config.model;
    meta["train_step"] = model->step;
    meta["skeleton_fit"] = a.skeleton_fit;
    const apps::SamplingFlags& f = a.flags;
    const int visited = f.sampler == "ddpm" || f.steps == 0 ? 100 : f.steps;
    meta["sampler"] = f.sampler == "ddpm" ? fmt::format("ddpm {}", visited)
                                          : fmt::format("ddim {} {} eta {}", visited, f.spacing, f.eta);
    meta["uncond_camera"] = f.uncond_camera;
    if (model->config.stage != pipeline::Stage::Mdm3d) {
      meta["height_norm"] = f.height_norm;
      meta["floor"] = f.floor;
      meta["chirality"] = f.chirality;
    }
    meta["guidance"] = f.guidance ? *f.guidance : pipeline::default_guidance(*model);
    if (model->config.stage != pipeline::Stage::Mdm3d) meta["views"] = f.views;
    meta["consistency_block"] = model->config.stage == pipeline::Stage::TwoD || f.consistency_block;
  } else if (name.empty()) {
    name = a.through_views ? fmt::format("Real through {} views", a.through_views) : "Real";
  }
  pipeline::RealTransform transform;
  if (a.through_views) {
    const int v = a.through_views;
    const geometry::HeightNorm hn = geometry::height_norm(a.flags.height_norm);
    const geometry::FloorMode fl = geometry::floor_mode(a.flags.floor);
    transform = [v, hn, fl](const Tensor& f, uint64_t seed) {
      return pipeline::views_round_trip(f, v, seed, hn, fl);
    };
    meta["through_views"] = v;
    meta["height_normalization"] = hn != geometry::HeightNorm::None;  // the old key, kept
    meta["height_norm"] = a.flags.height_norm;
    meta["floor"] = a.flags.floor;
  }
  const auto t0 = std::chrono::steady_clock::now();
  eval::MethodResult res = pipeline::evaluate(
      *ev, items, a.real ? nullptr : &source, a.protocol, name,
      [](const std::string& line) { std::fprintf(stderr, "m23-eval: %s\n", line.c_str()); }, transform);
  if (world.size() > 1) {
    // Rank r holds replications r, r + N, ...: its k-th value of a metric is replication r + k N.
    const nlohmann::json mine = {{"values", res.values}, {"metadata", res.metadata}};
    const std::vector<std::string> all = world.gather_bytes(mine.dump());
    if (!world.is_root()) return 0;
    std::map<std::string, std::vector<double>> merged;
    double gen_seconds = 0;
    for (size_t r = 0; r < all.size(); ++r) {
      const nlohmann::json j = nlohmann::json::parse(all[r]);
      gen_seconds += j.at("metadata").value("generation_seconds", 0.0);
      for (const auto& [key, vals] : j.at("values").items()) {
        std::vector<double>& m = merged[key];
        m.resize(static_cast<size_t>(a.protocol.replications), std::nan(""));
        for (size_t k = 0; k < vals.size(); ++k) m[r + k * all.size()] = vals[k].get<double>();
      }
    }
    for (const auto& [key, vals] : merged)
      for (size_t i = 0; i < vals.size(); ++i)
        M23_CHECK(!std::isnan(vals[i]), "m23-eval: replication {} of {} came back from no rank", i, key);
    res.values = std::move(merged);
    res.metadata["generation_seconds"] = gen_seconds;
    res.metadata["ranks"] = world.size();
  }
  res.note = a.note;
  for (auto& [k, v] : meta.items()) res.metadata[k] = v;
  res.metadata["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  res.metadata["split"] = a.split;
  res.metadata["threads"] = num_threads();
  // Replace a method of the same name.
  std::vector<eval::MethodResult> kept;
  for (auto& m : table.methods)
    if (m.name != name) kept.push_back(std::move(m));
  table.methods = std::move(kept);
  table.methods.push_back(std::move(res));
  table.metadata["evaluator"] = a.evaluator.starts_with("t2m:")
                                    ? "t2m:" + fs::absolute(a.evaluator.substr(4)).lexically_normal().string()
                                    : fs::absolute(a.evaluator).lexically_normal().string();
  table.metadata["data"] = fs::absolute(a.data).lexically_normal().string();
  write_outputs(table, a);
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return m23::apps::tool_main_mpi("m23-eval", run, argc, argv); }
