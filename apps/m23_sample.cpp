// m23-sample: text -> 3D motion with a trained checkpoint (m23-train), as SPEC §4-§5 sample: V views
// drawn jointly (world noise, guidance), triangulated, the root integrated, heights normalised.
//   m23-sample --checkpoint runs/mv/checkpoint.safetensors --text "a person walks forward" -o out
//   m23-sample --checkpoint C --text-file prompts.txt --seconds 4 --num 3 --sampler ddim --steps 25 -o out
// Defaults: the published sampler (DDPM, all 100 steps, fresh world noise at every step), the
// published guidance branch (--uncond-camera zero) and the recovery's --height-norm / --floor of
// pipeline/sample.h SampleOptions (see geometry/triangulation.h for the rules and the measurements).
// For each sample NAME (prompt index, sample index, the first words): NAME.npy joints (F, 22, 3) in
// HumanML3D conventions (metres, y up, floor 0, facing +z) at 30 fps, NAME.bvh, NAME.gif (a preview:
// the 3D skeleton over its ground grid and trajectory beside the V generated 2D views, see
// geometry/render_views.h; --no-gif leaves it out) and NAME.json (the settings). A 2D checkpoint samples its
// views MAS-style: the consistency block is then always on. An mdm3d checkpoint (the MDM-3D baseline,
// SPEC §7) draws HumanML3D features directly (guidance 2.5 by default, MDM's) and turns them into
// joints by recover_from_ric: its motions are at 20 fps (--seconds, --frames, the BVH, the GIF and
// the JSON's fps say so), its GIF is the 3D panel only, and it has no views. --save-views also
// writes NAME.views.npy, the V views a 2d / mv model generated ((V, F, 22, 2), render/render_views.h); with
// --views 1 one view is drawn alone (a pretraining camera, no consistency block) and that, its GIF
// and its JSON are all it writes: one view has no 3D motion.
// Both kinds of joints are fitted to one skeleton with fixed bone lengths (geometry/skeleton_fit.h;
// --fit-sigma smooths the bone directions over time), so the npy, the BVH and the GIF are the same
// motion with constant bones; --raw-joints writes the joints as sampled. NAME.json's skeleton_fit
// records the settings, the bone lengths and how far the fit moved the joints.
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli_checks.h"
#include "apps/progress.h"
#include "apps/sampling_flags.h"
#include "apps/tool_main_mpi.h"
#include "dist/dist.h"
#include "geometry/bvh.h"
#include "geometry/bvh_smpl.h"
#include "geometry/humanml3d.h"
#include "geometry/skeleton_fit.h"
#include "geometry/triangulation.h"
#include "nn/models/clip_text_encoder.h"
#include "nn/models/text_encoder.h"
#include "pipeline/generate.h"
#include "pipeline/sample.h"
#include "pipeline/trained_model.h"
#include "render/render.h"
#include "render/render_views.h"
#include "tensor/error.h"
#include "tensor/io_common.h"
#include "tensor/io_npy.h"
#include "tensor/threads.h"
#include "text/utf8.h"
#include "text/vocabulary.h"

namespace {

using namespace m23;
namespace fs = std::filesystem;

std::string slug(const std::string& text) {
  std::string out;
  for (char c : text) {
    if (std::isalnum(static_cast<unsigned char>(c)))
      out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    else if (!out.empty() && out.back() != '_')
      out += '_';
    if (out.size() >= 32) break;
  }
  while (!out.empty() && out.back() == '_') out.pop_back();
  return out.empty() ? "empty" : out;
}

// The joints m23-sample writes (fitted to one skeleton unless raw) and the JSON record of the fit.
struct OutputJoints {
  Tensor joints;
  std::vector<double> bone_lengths;  // empty when raw: the BVH uses the clip's mean lengths
  nlohmann::ordered_json record;
};

// joints: the sample's (fitted by the pipeline when `fit` is set, else raw).
OutputJoints output_joints(const Tensor& joints, const std::optional<geometry::SkeletonFit>& fitted,
                           const geometry::SkeletonFitOptions& o) {
  if (!fitted) return {joints, {}, {{"enabled", false}}};
  const geometry::SkeletonFit& fit = *fitted;
  nlohmann::ordered_json r = {{"enabled", true},
                              {"smooth_sigma_frames", o.smooth_sigma},
                              {"symmetric", o.symmetric},
                              {"anchor", geometry::anchor_name(o.anchor)},
                              {"keep_floor", o.keep_floor},
                              {"bone_lengths_m", fit.bone_lengths},
                              {"input_bone_length_range", fit.input_length_range},
                              {"mean_displacement_m", fit.mean_displacement},
                              {"max_displacement_m", fit.max_displacement},
                              {"mean_foot_displacement_m", fit.mean_foot_displacement},
                              {"max_foot_displacement_m", fit.max_foot_displacement},
                              {"degenerate_bones", fit.degenerate}};
  return {joints, fit.bone_lengths, std::move(r)};
}

// A directory's regular files as one string (name length, name, size, bytes; 8-byte little-endian
// counts), and back: how the ranks of a data-parallel run send rank 0 what they wrote.
std::string pack_files(const fs::path& dir) {
  std::string out;
  const auto put = [&out](uint64_t n) { out.append(reinterpret_cast<const char*>(&n), sizeof n); };
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files) {
    std::ifstream in(f, std::ios::binary);
    const std::string name = f.filename().string(),
                      bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    M23_CHECK(in.good() || in.eof(), "m23-sample: cannot read {}", f.string());
    put(name.size());
    out += name;
    put(bytes.size());
    out += bytes;
  }
  return out;
}

void unpack_files(const std::string& packed, const fs::path& dir) {
  size_t at = 0;
  const auto get = [&]() {
    uint64_t n = 0;
    M23_CHECK(at + sizeof n <= packed.size(), "m23-sample: a rank's files arrived truncated");
    std::memcpy(&n, packed.data() + at, sizeof n);
    at += sizeof n;
    M23_CHECK(n <= packed.size() - at, "m23-sample: a rank's files arrived truncated");
    return n;
  };
  while (at < packed.size()) {
    const uint64_t nn = get();
    const std::string name = packed.substr(at, nn);
    at += nn;
    M23_CHECK(name.find('/') == std::string::npos && name != "." && name != "..",
              "m23-sample: bad file name '{}'", name);
    const uint64_t nb = get();
    write_text_atomic(dir / name, std::string_view(packed).substr(at, nb), "m23-sample");
    at += nb;
  }
}

int run(int argc, char** argv) {
  CLI::App app{
      "m23-sample: text -> 3D human motion with a Motion-2-to-3 checkpoint (npy, BVH, GIF, JSON per sample)"};
  app.footer(
      "Licences travel with models: the default checkpoint is trained on the Bandai-Namco Research Motion "
      "Dataset\n(CC BY-NC 4.0): it and the motions it makes are for non-commercial use only, with "
      "attribution "
      "(models/README.md,\nmodels/LICENSE-bandai-CC-BY-NC-4.0.txt). models/m23-small-procedural.safetensors "
      "is "
      "licence-free. Every\nsample's .json records its checkpoint's licences, and the tool prints them.");
  std::string checkpoint, out, text_file;
  std::vector<std::string> texts;
  double seconds = 4;
  int64_t frames = 0;
  int num = 1, threads = 0;
  uint64_t seed = 0;
  apps::SamplingFlags flags;
  bool no_gif = false, raw_joints = false, save_views = false;
  double view_step = 0;
  geometry::SkeletonFitOptions fit_options;
  checkpoint = M23_SHIPPED_CHECKPOINT;
  app.add_option(
         "--checkpoint", checkpoint,
         "checkpoint.safetensors written by m23-train (default: the small model trained on the built-in "
         "procedural data that ships in models/)")
      ->capture_default_str();
  app.add_option("--text", texts, "a prompt (repeatable)");
  app.add_option("--text-file", text_file, "prompts, one per line");
  app.add_option("--seconds", seconds, "length in seconds")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 60.0));
  app.add_option("--frames", frames,
                 "length in frames at the model's rate, 30 fps (mdm3d: 20 fps), instead of --seconds")
      ->check(CLI::Range(2, 5000));
  flags.declare(app);
  app.add_option("--seed", seed, "seed of the noise and cameras")->capture_default_str();
  app.add_option("--num", num, "samples per prompt")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_flag("--no-gif", no_gif, "do not write the NAME.gif previews");
  app.add_option("--view-step", view_step,
                 "2d / mv, --views >= 2: the cameras' azimuth from one view to the next, degrees (default "
                 "360 / views, the published ring; an mv model was trained on that ring only)")
      ->check(CLI::Range(0.0, 360.0));
  app.add_flag("--save-views", save_views,
               "2d / mv: also write NAME.views.npy, the V generated 2D views (V, F, 22, 2), box-normalised "
               "local motion in the cameras' image axes (always written with --views 1)");
  app.add_flag("--raw-joints", raw_joints,
               "write the joints as sampled (triangulated / recovered, bones of varying length) instead of "
               "fitting them to one skeleton");
  app.add_option("--fit-sigma", fit_options.smooth_sigma,
                 "skeleton fit: Gaussian sigma (frames) smoothing bone directions over time (0: none)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 100.0));
  app.add_flag("--fit-symmetric", fit_options.symmetric,
               "skeleton fit: give left and right bones one length (the mean of the two)");
  app.add_option("-o,--output", out, "output directory")->required();
  app.add_option("--threads", threads, "OpenMP threads")->check(CLI::Range(1, 1024));
  m23::apps::require_finite_numbers(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  flags.check();
  if (threads > 0) set_num_threads(threads);
  M23_CHECK(fs::exists(checkpoint), "m23-sample: checkpoint {} does not exist{}", checkpoint,
            checkpoint == M23_SHIPPED_CHECKPOINT ? " (the shipped default: pass --checkpoint FILE)" : "");
  // Every prompt is valid UTF-8 before anything is loaded or written (it goes into JSON and file names).
  for (size_t p = 0; p < texts.size(); ++p)
    text::check_utf8(texts[p], fmt::format("m23-sample: --text {}", p + 1));
  if (!text_file.empty()) {
    const std::string all = read_text_file_bounded(text_file, "m23-sample: --text-file");
    size_t pos = 0;
    for (int line_no = 1; pos < all.size(); ++line_no) {
      size_t eol = all.find('\n', pos);
      if (eol == std::string::npos) eol = all.size();
      std::string line = all.substr(pos, eol - pos);
      pos = eol + 1;
      if (!line.empty() && line.back() == '\r') line.pop_back();
      text::check_utf8(line, fmt::format("m23-sample: {}:{}", text_file, line_no));
      if (line.find_first_not_of(" \t") != std::string::npos) texts.push_back(line);
    }
  }
  M23_CHECK(!texts.empty(), "m23-sample: no prompt (--text or --text-file)");

  const pipeline::TrainedModel tm = pipeline::load_trained(checkpoint, !flags.raw_weights, flags.text);
  const bool mdm3d = tm.config.stage == pipeline::Stage::Mdm3d;
  const double fps = pipeline::model_fps(tm);
  if (frames == 0) frames = static_cast<int64_t>(std::lround(seconds * fps));
  M23_CHECK(frames >= 2, "m23-sample: --seconds {} is {} frames at {} fps; need at least 2", seconds, frames,
            fps);
  const double guidance = flags.guidance.value_or(pipeline::default_guidance(tm));
  bool cb = flags.consistency_block;
  M23_CHECK(!mdm3d || (!cb && !app.count("--views")),
            "m23-sample: {} is an mdm3d checkpoint (HumanML3D features, no views): --views and "
            "--consistency-block do not apply",
            checkpoint);
  M23_CHECK(!app.count("--view-step") || (!mdm3d && flags.views >= 2),
            "m23-sample: --view-step is for 2 or more views of a 2d / mv checkpoint");
  M23_CHECK(!mdm3d || !save_views, "m23-sample: {} is an mdm3d checkpoint: it draws no views to save",
            checkpoint);
  const bool mv = tm.model->config().multiview;
  // --views 1: one view drawn by itself, without the consistency block or a 3D motion (what the
  // denoiser draws when no other view constrains it).
  const bool one_view = flags.views == 1;
  M23_CHECK(!one_view || !cb,
            "m23-sample: --views 1 draws one view alone: there is nothing for --consistency-block to "
            "triangulate");
  if (!mv && !mdm3d && !one_view) cb = true;  // a 2D model's views agree only through the consistency block
  pipeline::SampleOptions so;
  flags.fill(so);
  so.frames = frames;
  so.consistency_block = cb;
  so.recover = !one_view;
  if (!raw_joints && !one_view) so.skeleton_fit = fit_options;  // recovery -> placement -> fit -> floor rule
  const pipeline::UncondCamera ucam = pipeline::uncond_camera(flags.uncond_camera);
  const int views = flags.views;
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  // What the model or the preview cannot draw is refused now, before any output exists.
  M23_CHECK(frames + 1 <= tm.model->config().max_len,
            "m23-sample: --frames {}: this model draws at most {} frames (its positional table has {} rows)",
            frames, tm.model->config().max_len - 1, tm.model->config().max_len);
  if (!no_gif) {
    const render::PreviewOptions po;
    const render::PreviewLayout L = render::preview_layout(mdm3d ? 1 : views, po);  // >= the one-view panel
    const uint64_t w = mdm3d ? static_cast<uint64_t>(po.scene.width) : static_cast<uint64_t>(L.width);
    const uint64_t h = mdm3d ? static_cast<uint64_t>(po.scene.height) : static_cast<uint64_t>(L.height);
    const uint64_t bytes = static_cast<uint64_t>(frames) * w * h;
    M23_CHECK(
        bytes <= render::kMaxRenderBytes,
        "m23-sample: a preview of {} frames of {}x{} pixels would take {} MiB (at most {}): fewer frames, or "
        "--no-gif",
        frames, w, h, bytes >> 20, render::kMaxRenderBytes >> 20);
  }
  // An output directory this run creates is removed again if the run fails before writing into it.
  struct RemoveIfEmpty {
    fs::path dir;
    bool armed;
    ~RemoveIfEmpty() {
      std::error_code ec;
      if (armed && fs::is_directory(dir, ec) && fs::is_empty(dir, ec)) fs::remove(dir, ec);
    }
  };
  // Under mpirun the samples are shared out over the ranks (sample i to rank i mod N; each sample's
  // noise is its own stream, so the files are those one process writes); the other ranks write into
  // a directory of their own and send rank 0 their files at the end.
  const dist::World& world = dist::World::get();
  const fs::path own_dir =
      world.is_root()
          ? fs::path(out)
          : fs::temp_directory_path() / fmt::format("m23-sample-rank{}-{}", world.rank(), ::getpid());
  const RemoveIfEmpty cleanup{out, world.is_root() && !fs::exists(out)};
  fs::create_directories(own_dir);
  if (world.is_root())
    std::fprintf(
        stderr,
        "m23-sample: %s (stage %s, %s, step %lld, %s), %zu prompt(s) x %d, %lld frames at %g fps, %s, "
        "%s, guidance %g%s\n",
        checkpoint.c_str(), to_string(tm.config.stage), tm.model->config().str().c_str(),
        static_cast<long long>(tm.step), flags.raw_weights ? "raw weights" : "EMA weights", texts.size(), num,
        static_cast<long long>(frames), fps,
        mdm3d ? "HumanML3D features" : fmt::format("{} views", views).c_str(), flags.sampler.c_str(),
        guidance, cb ? ", consistency block" : "");
  // The licences of the data the model learned from travel with it (and into every sample's JSON).
  for (const std::string& l : tm.config.licences)
    if (world.is_root()) std::fprintf(stderr, "m23-sample: trained on data under: %s\n", l.c_str());
  if (world.size() > 1 && world.is_root())
    std::fprintf(stderr, "m23-sample: %zu samples over %d ranks (MPI)\n",
                 texts.size() * static_cast<size_t>(num), world.size());
  // What the model cannot read of a prompt is said, not silently changed.
  if (const auto* te = dynamic_cast<const nn::TransformerTextEncoder*>(tm.text.get()))
    for (size_t p = 0; p < texts.size(); ++p) {
      const text::Vocabulary::Coverage c = te->vocabulary().coverage(texts[p], te->config().max_tokens);
      if (!c.unknown.empty())
        std::fprintf(stderr,
                     "m23-sample: warning: prompt %zu: %zu word(s) the model never saw, read as <unk>: %s "
                     "(its vocabulary has %lld words)\n",
                     p + 1, c.unknown.size(), fmt::format("'{}'", fmt::join(c.unknown, "', '")).c_str(),
                     static_cast<long long>(te->vocabulary().size() - 4));
      if (c.dropped > 0)
        std::fprintf(
            stderr,
            "m23-sample: warning: prompt %zu: %lld words, the last %lld dropped (%lld tokens at most)\n",
            p + 1, static_cast<long long>(c.words), static_cast<long long>(c.dropped),
            static_cast<long long>(te->config().max_tokens - 2));
    }
  if (const auto* ce = dynamic_cast<const nn::ClipTextEncoder*>(tm.text.get()))
    for (size_t p = 0; p < texts.size(); ++p)
      if (const int64_t n = ce->token_count(texts[p]); n > ce->context() && world.is_root())
        std::fprintf(
            stderr,
            "m23-sample: warning: prompt %zu: %lld CLIP tokens, more than its context of %lld: the model "
            "reads the first %lld and end-of-text (openai/CLIP's truncate=True)\n",
            p + 1, static_cast<long long>(n), static_cast<long long>(ce->context()),
            static_cast<long long>(ce->context() - 2));
  const bool gif = !no_gif;
  size_t item = 0;
  for (size_t p = 0; p < texts.size(); ++p)
    for (int k = 0; k < num; ++k) {
      if (item++ % static_cast<size_t>(world.size()) != static_cast<size_t>(world.rank())) continue;
      // Each sample draws from its own stream, a function of --seed, its prompt and its index alone,
      // so that it comes out the same whatever else is asked in the same run.
      const uint64_t own_seed = pipeline::sample_seed(seed, texts[p], k);
      Generator gen(own_seed);
      const std::string name = fmt::format("{:02d}_{:02d}_{}", p, k, slug(texts[p]));
      apps::Progress progress(name, so.sampler.steps == 0 ? schedule.steps : so.sampler.steps, 0, 25);
      const diffusion::ProgressFn on_step = [&](int done, int) { progress.update(done); };
      const fs::path base = own_dir / name;
      Tensor joints, view_images;
      std::optional<geometry::SkeletonFit> fit;
      double view_disagreement = 0;
      bool chirality_reflected = false;
      render::PreviewOptions po;
      po.scene.fps = fps;
      if (mdm3d) {  // features -> joints; the preview is the 3D panel alone
        const std::vector<Tensor> f =
            pipeline::sample_features(tm, {texts[p]}, {frames}, so.sampler, guidance, gen, on_step);
        joints = geometry::recover_from_ric(f[0]);
        if (!raw_joints) {
          geometry::SkeletonFit r = geometry::fit_skeleton(joints, fit_options);
          joints = geometry::to_tensor(r.joints);
          r.joints = {};
          fit = std::move(r);
        }
      } else {
        const auto cams = pipeline::sample_cameras(1, views, gen, view_step);
        const Tensor cam = pipeline::camera_embeddings(cams);
        const diffusion::Model model =
            pipeline::denoiser_model(*tm.model, *tm.text, {texts[p]}, cam, guidance, ucam);
        const auto s = pipeline::sample_motions(model, cams, tm.stats, schedule, so, gen, on_step);
        joints = s[0].joints;
        fit = s[0].fit;
        view_disagreement = s[0].view_disagreement;
        chirality_reflected = s[0].chirality_reflected;
        view_images = s[0].views;
        // The generated views, (V, F, 22, 2) box-normalised local motion (SPEC §1;
        // render/render_views.h), in the cameras' image axes (x right, y down).
        if (save_views || one_view) save_npy(base.string() + ".views.npy", view_images);
      }
      nlohmann::ordered_json fit_record;
      if (one_view) {  // the view alone: no 3D motion, so no .npy of joints and no BVH
        if (gif) {
          render::ViewPanelOptions vp = po.panel;
          vp.size = po.scene.height;
          std::vector<render::IndexedImage> images;
          for (int64_t f = 0; f < frames; ++f)
            images.push_back(render::render_view_panel(view_images, 0, f, vp));
          render::write_gif(base.string() + ".gif", images, fps);
        }
      } else {
        const OutputJoints oj = output_joints(joints, fit, fit_options);
        if (gif && mdm3d) render::render_motion(oj.joints, base.string() + ".gif", po.scene);
        // the 3D motion beside the V views the model generated
        if (gif && !mdm3d) render::render_preview(oj.joints, view_images, base.string() + ".gif", po);
        save_npy(base.string() + ".npy", oj.joints);
        geometry::write_bvh(
            base.string() + ".bvh",
            geometry::smpl22_to_bvh(oj.joints, {.fps = fps, .bone_lengths = oj.bone_lengths}));
        fit_record = oj.record;
      }
      // The settings; a 3D motion also records its cameras' step, the recovery and the skeleton fit.
      const bool recovered = !mdm3d && !one_view;
      nlohmann::ordered_json settings = {{"text", texts[p]},
                                         {"checkpoint", checkpoint},
                                         {"stage", to_string(tm.config.stage)},
                                         {"step", tm.step},
                                         {"model", tm.model->config().str()},
                                         {"frames", frames},
                                         {"fps", static_cast<int>(fps)}};
      if (!mdm3d) settings["views"] = views;
      if (recovered) settings["view_step_deg"] = view_step > 0 ? view_step : 360.0 / views;
      settings["data_licences"] = tm.config.licences;
      if (recovered) settings["view_disagreement"] = view_disagreement;
      settings["sampler"] = flags.sampler;
      settings["steps"] = flags.steps;
      settings["eta"] = flags.eta;
      settings["spacing"] = flags.spacing;
      settings["guidance"] = guidance;
      if (!mdm3d) {
        settings["uncond_camera"] = flags.uncond_camera;
        settings["consistency_block"] = cb;
      }
      if (recovered) {
        settings["height_norm"] = flags.height_norm;
        settings["floor"] = flags.floor;
        settings["chirality"] = flags.chirality;
        settings["chirality_reflected"] = chirality_reflected;
      }
      settings["ema"] = !flags.raw_weights;
      settings["seed"] = seed;
      settings["sample"] = k;
      settings["sample_seed"] = own_seed;  // = pipeline::sample_seed(seed, text, sample)
      if (!one_view) settings["skeleton_fit"] = fit_record;
      write_text_atomic(base.string() + ".json", settings.dump(2) + "\n", "m23-sample");
      if (one_view)
        std::fprintf(stderr, "m23-sample: %s.{views.npy,%sjson} (one view, no 3D)\n",
                     (fs::path(out) / name).c_str(), gif ? "gif," : "");
      else
        std::fprintf(stderr, "m23-sample: %s.{npy,bvh,%s%sjson}\n", (fs::path(out) / name).c_str(),
                     save_views && !mdm3d ? "views.npy," : "", gif ? "gif," : "");
    }
  if (world.size() > 1) {
    const std::vector<std::string> got =
        world.gather_bytes(world.is_root() ? std::string() : pack_files(own_dir));
    if (world.is_root()) {
      for (size_t r = 1; r < got.size(); ++r) unpack_files(got[r], out);
    } else {
      std::error_code ec;
      fs::remove_all(own_dir, ec);
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return m23::apps::tool_main_mpi("m23-sample", run, argc, argv); }
