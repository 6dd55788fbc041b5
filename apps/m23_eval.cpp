// m23-eval: the HumanML3D metrics (SPEC §8) of a model, or of the real motions, on a 3D dataset's
// split, with a T2M evaluator trained by `m23-train --stage evaluator`; and the physics metrics of
// eval/physics.h (skating, penetration, floating, jerk, bone lengths) of the same motions.
//   m23-eval --evaluator runs/eval/evaluator.safetensors --data DIR --split test --real -o table.json
//   m23-eval --evaluator E --data DIR --checkpoint runs/mv/checkpoint.safetensors --name M23 -o table.json
//   m23-eval --merge a.json b.json -o table.json --markdown table.md
// A results file given with -o that exists gets the method added (a method of the same name is
// replaced), so one file collects a whole table; it is written atomically, and a failed run leaves
// it as it was. Every replication draws new captions, crops and samples (mean ± 1.96·std/√reps).
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "apps/progress.h"
#include "apps/tool_main.h"
#include "data/layout.h"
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
  bool real = false, consistency_block = false, raw = false, no_height_norm = false, skeleton_fit = false;
  int through_views = 0;
  int views = 4;
  std::optional<double> guidance;
  std::string sampler = "ddpm";  // the published sampler (SPEC §4)
  int steps = 0;                 // 0: all of the model's 100
  double eta = 0;
  std::string spacing = "trailing", uncond_camera = "zero";
  std::string height_norm = geometry::height_norm_name(pipeline::SampleOptions{}.height_norm);
  std::string floor = geometry::floor_mode_name(pipeline::SampleOptions{}.floor);
  std::string chirality = geometry::chirality_name(pipeline::SampleOptions{}.chirality);
  int64_t batch = 32;
  int threads = 0;
  pipeline::ProtocolOptions protocol;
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
  app.add_option("--evaluator", a.evaluator, "evaluator checkpoint (m23-train --stage evaluator)");
  app.add_option("--data", a.data, "3D dataset directory (HumanML3D layout) with the captions");
  app.add_option("--split", a.split, "split to evaluate on")->capture_default_str();
  app.add_option("--checkpoint", a.checkpoint, "the model to evaluate (m23-train checkpoint or export)");
  app.add_flag("--real", a.real, "evaluate the dataset's own motions (the 'Real' row)");
  app.add_option("--through-views", a.through_views,
                 "with --real: each real motion seen by the multi-view stage's V cameras and recovered in 3D "
                 "as a sample is (no model): what the 2D representation and the recovery cost")
      ->check(CLI::Range(2, 16));
  app.add_flag("--no-height-normalization", a.no_height_norm, "the same as --height-norm none");
  app.add_option(
         "--height-norm", a.height_norm,
         "mv / 2d / --through-views: the 3D recovery's height normalisation: per frame (the published, "
         "SPEC §5), one median scale per clip, or none")
      ->capture_default_str()
      ->check(CLI::IsMember({"frame", "clip", "none"}));
  app.add_option("--floor", a.floor,
                 "mv / 2d / --through-views: none (the published) or envelope (the lowest joint's lower "
                 "envelope put on the floor, geometry/triangulation.h)")
      ->capture_default_str()
      ->check(CLI::IsMember({"none", "envelope"}));
  app.add_option(
         "--chirality", a.chirality,
         "mv / 2d: feet (a recovered clip that is its own mirror image, hips facing against its feet, "
         "is reflected back, its joints keeping their labels) or none")
      ->capture_default_str()
      ->check(CLI::IsMember({"feet", "none"}));
  app.add_flag("--skeleton-fit", a.skeleton_fit,
               "--checkpoint: evaluate the motions fitted to one skeleton with fixed bone lengths "
               "(geometry/skeleton_fit.h, what m23-sample writes by default) instead of the raw recovery");
  app.add_option("--name", a.name, "method name in the table (default: Real, or the checkpoint's stage)");
  app.add_option("--note", a.note, "a note shown after the name");
  app.add_option("--views", a.views, "2d / mv: views drawn jointly")
      ->capture_default_str()
      ->check(CLI::Range(2, 16));
  app.add_flag("--consistency-block", a.consistency_block,
               "mv: triangulate and re-project x0 at every step (w/ CB); always on for a 2d model (MAS)");
  app.add_option("--guidance", a.guidance,
                 "classifier-free guidance (default: 2.5 for mdm3d, 1.0 otherwise)");
  app.add_option("--sampler", a.sampler, "ddpm (the published, every step) or ddim")
      ->capture_default_str()
      ->check(CLI::IsMember({"ddim", "ddpm"}));
  app.add_option("--steps", a.steps, "DDIM steps (0: all of the model's 100; ddpm: always all)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
  app.add_option("--eta", a.eta, "DDIM eta")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--spacing", a.spacing, "DDIM timestep spacing (diffusers'): trailing, linspace or leading")
      ->capture_default_str()
      ->check(CLI::IsMember({"leading", "linspace", "trailing"}));
  app.add_option("--uncond-camera", a.uncond_camera,
                 "guidance != 1: the unconditional rows' cameras, zero (the published) or keep")
      ->capture_default_str()
      ->check(CLI::IsMember({"zero", "keep"}));
  app.add_option("--batch", a.batch, "samples per denoiser batch")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_flag("--raw-weights", a.raw, "sample with a trainer checkpoint's raw weights instead of its EMA");
  app.add_option("--replications", a.protocol.replications, "replications (the paper: 20)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_flag("--all-captions", a.protocol.all_captions,
               "one item per (clip, caption) instead of one random caption per clip (small splits)");
  app.add_option("--diversity-times", a.protocol.diversity_times, "Diversity pairs (at most the items)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--mm-texts", a.protocol.mm_texts, "MultiModality texts (0: not computed; the paper: 100)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--mm-gens", a.protocol.mm_gens, "MultiModality generations per text (the paper: 30)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--mm-times", a.protocol.mm_times, "MultiModality pairs per text (the paper: 10)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--seed", a.protocol.seed, "seed of the captions, crops, order and samples")
      ->capture_default_str();
  app.add_option("-o,--output", a.out, "results JSON (added to when it exists)");
  app.add_option("--markdown", a.markdown, "also write the whole table as Markdown here");
  app.add_option("--merge", a.merge, "instead of evaluating: merge these results files into -o / --markdown")
      ->expected(1, -1);
  app.add_option("--threads", a.threads, "OpenMP threads (default: M23_THREADS or the cores)")
      ->check(CLI::Range(1, 1024));
  CLI11_PARSE(app, argc, argv);
  if (a.threads > 0) set_num_threads(a.threads);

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
  M23_CHECK(!a.no_height_norm || !app.count("--height-norm") || a.height_norm == "none",
            "--no-height-normalization contradicts --height-norm {}", a.height_norm);
  if (a.no_height_norm) a.height_norm = "none";
  M23_CHECK(fs::is_directory(a.data), "--data {}: no such directory", a.data);
  M23_CHECK(a.checkpoint.empty() || fs::is_regular_file(a.checkpoint), "--checkpoint {}: no such file",
            a.checkpoint);
  M23_CHECK(a.protocol.mm_texts == 0 || a.protocol.mm_gens >= a.protocol.mm_times,
            "--mm-gens {} must be >= --mm-times {}", a.protocol.mm_gens, a.protocol.mm_times);
  eval::ResultsTable table;
  if (!a.out.empty() && fs::exists(a.out)) table = eval::read_results_json(a.out);  // malformed: error now
  auto ev = pipeline::Evaluator::load(a.evaluator);
  const auto clips = data::read_clips3d(a.data, a.split);
  const auto items = pipeline::evaluation_items(clips, ev->net().config().unit_length);
  M23_CHECK(!items.empty(), "--data {}: split '{}' has no clips with captions", a.data, a.split);
  std::fprintf(stderr, "m23-eval: %zu clips of %s (%s), %d replications, evaluator %s\n", items.size(),
               a.data.c_str(), a.split.c_str(), a.protocol.replications, a.evaluator.c_str());

  std::optional<pipeline::TrainedModel> model;
  pipeline::MotionSource source;
  nlohmann::json meta = nlohmann::json::object();
  std::string name = a.name;
  if (!a.real) {
    model = pipeline::load_trained(a.checkpoint, !a.raw);
    pipeline::GenerateOptions g;
    g.sampler.kind = diffusion::sampler_kind(a.sampler);
    g.sampler.steps = a.sampler == "ddpm" ? 0 : a.steps;
    g.sampler.eta = a.eta;
    g.sampler.spacing = diffusion::timestep_spacing(a.spacing);
    g.uncond_camera = pipeline::uncond_camera(a.uncond_camera);
    g.height_norm = geometry::height_norm(a.height_norm);
    g.floor = geometry::floor_mode(a.floor);
    g.chirality = geometry::chirality(a.chirality);
    g.skeleton_fit = a.skeleton_fit;
    g.guidance = a.guidance;
    g.views = a.views;
    g.consistency_block = a.consistency_block;
    g.batch = a.batch;
    source = pipeline::model_source(*model, g);
    if (name.empty()) name = to_string(model->config.stage);
    meta["checkpoint"] = fs::absolute(a.checkpoint).lexically_normal().string();
    meta["stage"] = to_string(model->config.stage);
    meta["model"] = model->config.model;
    meta["train_step"] = model->step;
    meta["skeleton_fit"] = a.skeleton_fit;
    const int visited = a.sampler == "ddpm" || a.steps == 0 ? 100 : a.steps;
    meta["sampler"] = a.sampler == "ddpm" ? fmt::format("ddpm {}", visited)
                                          : fmt::format("ddim {} {} eta {}", visited, a.spacing, a.eta);
    meta["uncond_camera"] = a.uncond_camera;
    if (model->config.stage != pipeline::Stage::Mdm3d) {
      meta["height_norm"] = a.height_norm;
      meta["floor"] = a.floor;
      meta["chirality"] = a.chirality;
    }
    meta["guidance"] = a.guidance ? *a.guidance : pipeline::default_guidance(*model);
    if (model->config.stage != pipeline::Stage::Mdm3d) meta["views"] = a.views;
    meta["consistency_block"] = model->config.stage == pipeline::Stage::TwoD || a.consistency_block;
  } else if (name.empty()) {
    name = a.through_views ? fmt::format("Real through {} views", a.through_views) : "Real";
  }
  pipeline::RealTransform transform;
  if (a.through_views) {
    const int v = a.through_views;
    const geometry::HeightNorm hn = geometry::height_norm(a.height_norm);
    const geometry::FloorMode fl = geometry::floor_mode(a.floor);
    transform = [v, hn, fl](const Tensor& f, uint64_t seed) {
      return pipeline::views_round_trip(f, v, seed, hn, fl);
    };
    meta["through_views"] = v;
    meta["height_normalization"] = hn != geometry::HeightNorm::None;  // the old key, kept
    meta["height_norm"] = a.height_norm;
    meta["floor"] = a.floor;
  }
  const auto t0 = std::chrono::steady_clock::now();
  eval::MethodResult res = pipeline::evaluate(
      *ev, items, a.real ? nullptr : &source, a.protocol, name,
      [](const std::string& line) { std::fprintf(stderr, "m23-eval: %s\n", line.c_str()); }, transform);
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
  table.metadata["evaluator"] = fs::absolute(a.evaluator).lexically_normal().string();
  table.metadata["data"] = fs::absolute(a.data).lexically_normal().string();
  write_outputs(table, a);
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return m23::apps::tool_main("m23-eval", run, argc, argv); }
