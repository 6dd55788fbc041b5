#pragma once
// The sampling flags of m23-sample and m23-eval, declared once: the sampler (--sampler, --steps,
// --eta, --spacing), guidance (--guidance, --uncond-camera), the views (--views,
// --consistency-block), the 3D recovery (--height-norm, --floor, --chirality) and the weights
// (--raw-weights, alias --no-ema). Both tools' --help lists them with the same text, a bad value
// gives the same error from both, and fill() turns them into pipeline's options.
//   apps::SamplingFlags flags;
//   flags.declare(app);
//   ... parse ...
//   flags.check();              // the checks between flags (before any work)
//   flags.fill(sample_options);  // pipeline::SampleOptions or pipeline::GenerateOptions
#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "diffusion/sampler.h"
#include "diffusion/schedule.h"
#include "geometry/triangulation.h"
#include "pipeline/generate.h"
#include "pipeline/sample.h"
#include "pipeline/trained_model.h"
#include "tensor/error.h"

namespace m23::apps {

struct SamplingFlags {
  std::string sampler = "ddpm";  // the published sampler (SPEC §4)
  int steps = 0;                 // DDIM's sampling steps; 0: all of the model's
  double eta = 0;
  std::string spacing = "trailing", uncond_camera = "zero";
  std::optional<double> guidance;  // unset: pipeline::default_guidance(model)
  int views = 4;
  bool consistency_block = false;
  bool raw_weights = false;  // --raw-weights / --no-ema: the raw weights instead of the EMA
  // --text-encoder / --clip-vocab: where a CLIP run's files are now (required for a published
  // checkpoint); --stats / --heads: a published checkpoint's (pipeline/published.h)
  pipeline::LoadOverrides text;
  std::string height_norm = geometry::height_norm_name(pipeline::SampleOptions{}.height_norm);
  std::string floor = geometry::floor_mode_name(pipeline::SampleOptions{}.floor);
  std::string chirality = geometry::chirality_name(pipeline::SampleOptions{}.chirality);

  void declare(CLI::App& app) {
    app.add_option("--sampler", sampler,
                   "ddpm (the published: every diffusion step) or ddim (fewer, --steps)")
        ->capture_default_str()
        ->check(CLI::IsMember({"ddpm", "ddim"}));
    app.add_option("--steps", steps,
                   "sampling steps: the denoiser passes per sample of --sampler ddim (0: all of the model's "
                   "100 diffusion steps; ddpm always takes all). Not training steps (m23-train --steps)")
        ->capture_default_str()
        ->check(CLI::Range(0, 1000));
    app.add_option("--eta", eta, "DDIM eta")->capture_default_str()->check(CLI::Range(0.0, 1.0));
    app.add_option("--spacing", spacing,
                   "DDIM timestep spacing (diffusers'): trailing and linspace start at t = 99, leading at "
                   "100 - 100 / steps")
        ->capture_default_str()
        ->check(CLI::IsMember({"leading", "linspace", "trailing"}));
    app.add_option("--guidance", guidance,
                   "classifier-free guidance scale (1: none; default 1, the released run, and 2.5 for an "
                   "mdm3d checkpoint, MDM's)");
    app.add_option("--uncond-camera", uncond_camera,
                   "guidance != 1: the unconditional rows' cameras, zero (the published) or keep")
        ->capture_default_str()
        ->check(CLI::IsMember({"zero", "keep"}));
    app.add_option("--views", views,
                   "2d / mv (not mdm3d): views drawn jointly; 1 (m23-sample only): one view drawn alone, "
                   "its 2D keypoints (NAME.views.npy) without a 3D motion")
        ->capture_default_str()
        ->check(CLI::Range(1, 16));
    app.add_flag("--consistency-block", consistency_block,
                 "mv: triangulate and re-project every x0 prediction (\"w/ CB\"); always on for a 2d model "
                 "(MAS); not mdm3d");
    app.add_option("--height-norm", height_norm,
                   "3D recovery (2d / mv; m23-eval --through-views too): height normalisation per frame (the "
                   "published, SPEC §5), one "
                   "median scale per clip, or none")
        ->capture_default_str()
        ->check(CLI::IsMember({"frame", "clip", "none"}));
    app.add_option("--floor", floor,
                   "3D recovery (2d / mv; m23-eval --through-views too): none (the published: the integrated "
                   "root height as is) or envelope "
                   "(the lowest joint's slowly varying lower envelope put on the floor)")
        ->capture_default_str()
        ->check(CLI::IsMember({"none", "envelope"}));
    app.add_option("--chirality", chirality,
                   "3D recovery (2d / mv): feet (a clip whose hips face against its feet, a mirror image, is "
                   "reflected back, its joints keeping their labels) or none (as triangulated)")
        ->capture_default_str()
        ->check(CLI::IsMember({"feet", "none"}));
    app.add_flag("--raw-weights,--no-ema", raw_weights,
                 "sample with a trainer checkpoint's raw weights instead of its EMA average (two spellings "
                 "of one flag)");
    app.add_option("--text-encoder", text.text_encoder,
                   "a checkpoint trained with CLIP's text encoder (m23-train --text-encoder): its weights "
                   "file now, clip:WEIGHTS or clip-pooled:WEIGHTS, the same kind as trained (default: the "
                   "path the checkpoint records); for a published checkpoint (the released .ckpt) CLIP "
                   "ViT-B/32, clip:ViT-B-32.pt, is required");
    app.add_option("--clip-vocab", text.clip_vocab,
                   "CLIP's bpe_simple_vocab_16e6.txt.gz for such a checkpoint (default: the path it records; "
                   "required for a published checkpoint)");
    app.add_option("--stats", text.stats,
                   "a published checkpoint's channel statistics, a (2, 44) .npy of mean and std (default: "
                   "the released model's, ALL_200H_NR of the published code)");
    app.add_option("--heads", text.heads,
                   "a published checkpoint's attention heads (default: its hyper-parameters, else 4)")
        ->check(CLI::Range(1, 1024));
  }

  // The checks between flags, after parsing and before any work.
  void check() const {
    M23_CHECK(sampler == "ddim" || steps == 0,
              "--steps {} is for --sampler ddim (ddpm takes all of the model's diffusion steps)", steps);
    M23_CHECK(steps <= diffusion::kDefaultSteps,
              "--steps {}: the models have {} diffusion steps, so at most {}", steps,
              diffusion::kDefaultSteps, diffusion::kDefaultSteps);
  }

  diffusion::SamplerOptions sampler_options() const {
    return {diffusion::sampler_kind(sampler), steps, eta, diffusion::timestep_spacing(spacing)};
  }

  void fill(pipeline::SampleOptions& o) const {
    o.views = views;
    o.sampler = sampler_options();
    o.consistency_block = consistency_block;
    o.height_norm = geometry::height_norm(height_norm);
    o.floor = geometry::floor_mode(floor);
    o.chirality = geometry::chirality(chirality);
  }

  void fill(pipeline::GenerateOptions& o) const {
    o.sampler = sampler_options();
    o.guidance = guidance;
    o.views = views;
    o.consistency_block = consistency_block;
    o.uncond_camera = pipeline::uncond_camera(uncond_camera);
    o.height_norm = geometry::height_norm(height_norm);
    o.floor = geometry::floor_mode(floor);
    o.chirality = geometry::chirality(chirality);
  }
};

}  // namespace m23::apps
