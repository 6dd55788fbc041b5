#pragma once
// Sampling with the Motion-2-to-3 pipeline (SPEC §4-§5): V views of a motion drawn jointly by a
// denoiser (with classifier-free guidance), view-consistent world noise, optionally the MAS
// consistency block at every step ("w/ CB": each x0 prediction triangulated and re-projected),
// then the views -> 3D, in this order: triangulation, height normalisation, root integration,
// the chirality rule, HumanML3D's placement (frame 0 at the origin facing +z, lowest point at 0), the
// optional skeleton fit, and last the floor rule, applied once to the joints that are returned.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "diffusion/sampler.h"
#include "geometry/camera.h"
#include "geometry/skeleton_fit.h"
#include "geometry/triangulation.h"
#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "pipeline/views.h"

namespace m23::pipeline {

inline constexpr double kReleasedGuidance = 1.0;  // SPEC §4: the released run (MDM: 2.5)

struct SampleOptions {
  int views = 4;
  int64_t frames = 120;  // at 30 fps
  diffusion::SamplerOptions sampler = {};
  bool consistency_block = false;
  bool world_noise = true;  // V > 1: noise drawn in 3D and projected (SPEC §4)
  // The recovery (geometry/triangulation.h): height normalisation and the floor rule. Defaults:
  // one scale per clip and the envelope floor (the published recipe: Frame and None; the
  // measurements are experiments/REPORT.md's).
  geometry::HeightNorm height_norm = geometry::HeightNorm::Clip;
  geometry::FloorMode floor = geometry::FloorMode::Envelope;
  // A recovered clip that is its own mirror image (geometry/triangulation.h) is reflected back,
  // before HumanML3D's placement (which turns the hips' facing to +z). None: left as recovered.
  geometry::Chirality chirality = geometry::Chirality::Feet;
  bool humanml3d_convention = true;  // floor at 0, frame 0 at the origin facing +z
  // Set: the placed joints are fitted to one skeleton with fixed bone lengths
  // (geometry/skeleton_fit.h; what m23-sample writes by default) before the floor rule.
  std::optional<geometry::SkeletonFitOptions> skeleton_fit;
  geometry::Projection projection = geometry::Projection::Orthographic;
  double box_size = 0;  // normalize_kp_2d's S for the recovery; 0 = unknown (orthographic only)
  // False: the views alone, no 3D (Sample::joints left undefined); required for views = 1, which
  // has nothing to triangulate (m23-sample --views 1: what one view of the denoiser draws by itself).
  bool recover = true;
};

struct Sample {
  Tensor views;  // (V, F, 22, 2) box-normalised local motion (channel statistics undone)
  std::vector<geometry::Camera> cameras;
  Tensor joints;  // (F, 22, 3)
  // With SampleOptions::skeleton_fit: the fit's bone lengths and figures (its joints are `joints`
  // before the floor rule, so fit->joints is left empty).
  std::optional<geometry::SkeletonFit> fit;
  // V >= 2: geometry::view_disagreement of the views (0 for the views of one 3D motion); 0 for V = 1.
  double view_disagreement = 0;
  bool chirality_reflected = false;  // SampleOptions::chirality reflected the clip
};

// The camera embedding of classifier-free guidance's unconditional rows. The published model trains
// with the text dropped (p = 0.1) and each view's camera zeroed (p = 0.1) and its unconditional
// branch is the empty text with zero cameras (SPEC §4): Zero, the default. Keep: the unconditional
// rows keep the cameras (only the text is dropped).
enum class UncondCamera { Zero, Keep };
UncondCamera uncond_camera(std::string_view name);  // "zero" or "keep"
const char* uncond_camera_name(UncondCamera c);

// The denoiser as a sampler model in the normalised channel space: x_t (B, V, 44, F), t -> x0. The
// captions (B) and the empty caption are encoded once; with guidance != 1 every call runs the
// conditional rows (captions, cam) and the unconditional rows (empty caption, zero cameras or cam
// as `uncond_cam` says) as one batch of 2B and returns uncond + guidance (cond - uncond). cam
// (B, V, 5) is used by a multi-view denoiser only.
diffusion::Model denoiser_model(nn::Denoiser& model, nn::TextEncoder& text,
                                const std::vector<std::string>& captions, const Tensor& cam,
                                double guidance = kReleasedGuidance,
                                UncondCamera uncond_cam = UncondCamera::Zero);

// Draws `cameras.size()` motions (each with its V cameras) with `model` (normalised channel
// space; stats undoes the normalisation) and recovers each in 3D.
std::vector<Sample> sample_motions(const diffusion::Model& model,
                                   const std::vector<std::vector<geometry::Camera>>& cameras,
                                   const ChannelStats& stats, const diffusion::NoiseSchedule& schedule,
                                   const SampleOptions& options, Generator& gen,
                                   const diffusion::ProgressFn& progress = {});

// The cameras of B samples: V = 1 one 2D pretraining camera each, V >= 2 the multi-view cameras
// (azimuth_step_deg between neighbours; 0: 360 / V, the published ring).
std::vector<std::vector<geometry::Camera>> sample_cameras(int64_t batch, int views, Generator& gen,
                                                          double azimuth_step_deg = 0);
// Their (B, V, 5) relative embeddings.
Tensor camera_embeddings(const std::vector<std::vector<geometry::Camera>>& cameras);

}  // namespace m23::pipeline
