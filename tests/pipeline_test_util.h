#pragma once
// Helpers of the pipeline tests (test_pipeline, test_train_step, test_sample): tiny model configs
// and padded batches of synthetic clips.
#include <cstdint>
#include <string>
#include <vector>

#include <map>

#include "data/batching.h"
#include "data/procedural.h"
#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "pipeline/trainer.h"
#include "tests/test_geometry_cameras_util.h"

namespace m23::testing {

// A denoiser of width `dim` (2 heads, ff 2 dim, text width dim, no dropout).
inline nn::DenoiserConfig tiny_denoiser(int64_t dim, int64_t layers, bool multiview) {
  nn::DenoiserConfig c;
  c.dim = dim;
  c.heads = 2;
  c.ff = 2 * dim;
  c.layers = layers;
  c.text_dim = dim;
  c.dropout = 0;
  c.multiview = multiview;
  return c;
}

// A one-layer learned text encoder of width `dim` (2 heads, ff 2 dim, no dropout).
inline nn::TextEncoderConfig tiny_text(int64_t dim) {
  nn::TextEncoderConfig c;
  c.dim = dim;
  c.heads = 2;
  c.ff = 2 * dim;
  c.layers = 1;
  c.dropout = 0;
  return c;
}

// Clip s = synthetic_joints(first[s] + lengths[s]) from frame first[s], padded to the longest.
inline data::Batch3D synthetic_batch(const std::vector<int64_t>& lengths, const std::vector<int64_t>& first,
                                     const std::vector<std::string>& captions) {
  data::Batch3D b;
  const int64_t B = static_cast<int64_t>(lengths.size());
  int64_t F = 0;
  for (int64_t l : lengths) F = std::max(F, l);
  b.joints = Tensor::zeros({B, F, 22, 3});
  for (int64_t s = 0; s < B; ++s) {
    const int64_t L = lengths[static_cast<size_t>(s)], f0 = first[static_cast<size_t>(s)];
    const Tensor j = synthetic_joints(f0 + L);
    std::copy(j.data() + f0 * 66, j.data() + (f0 + L) * 66, b.joints.data() + s * F * 66);
    b.names.push_back("clip" + std::to_string(s));
  }
  b.lengths = lengths;
  b.captions = captions;
  return b;
}

// The built-in default data for trainer tests: `clips` procedural clips of 2-3 s.
inline std::vector<data::Clip3D> procedural_clips(int64_t clips, uint64_t seed) {
  data::ProceduralOptions o;
  o.clips = clips;
  o.seed = seed;
  o.min_seconds = 2;
  o.max_seconds = 3;
  return data::generate_procedural(o);
}

// A small, quick trainer run: the small model on batches of 3 crops of 30-48 frames.
inline pipeline::TrainerConfig tiny_trainer_config() {
  pipeline::TrainerConfig c;
  c.model = "small";
  c.batch = 3;
  c.min_frames = 30;
  c.max_frames = 48;
  c.stats_batches = 2;
  c.seed = 5;
  return c;
}

// Every parameter's values by name (to compare two models exactly).
inline std::map<std::string, std::vector<float>> parameter_values(const nn::Module& m) {
  std::map<std::string, std::vector<float>> out;
  for (const auto& [n, p] : m.named_parameters()) out[n] = p.to_vector();
  return out;
}

}  // namespace m23::testing
