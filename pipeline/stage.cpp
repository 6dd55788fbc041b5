#include "pipeline/stage.h"

#include <cmath>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <utility>

#include "data/batching.h"
#include "nn/models/clip_text_encoder.h"
#include "nn/models/word_vectors.h"
#include "pipeline/checkpoint_meta.h"
#include "pipeline/features3d.h"
#include "tensor/error.h"

namespace m23::pipeline {
namespace {

using detail::json;
using detail::json_get;
using detail::json_or;

constexpr std::array<std::pair<Stage, const char*>, 5> kStages = {{{Stage::TwoD, "2d"},
                                                                   {Stage::MultiView, "mv"},
                                                                   {Stage::All, "all"},
                                                                   {Stage::Mdm3d, "mdm3d"},
                                                                   {Stage::Evaluator, "evaluator"}}};

}  // namespace

const char* to_string(Stage stage) {
  for (const auto& [s, name] : kStages)
    if (s == stage) return name;
  throw Error(fmt::format("stage {}: not a stage", static_cast<int>(stage)));
}

Stage parse_stage(std::string_view name) {
  for (const auto& [s, n] : kStages)
    if (name == n) return s;
  throw Error(fmt::format("unknown stage '{}' (known: {})", name, fmt::join(stage_names(), ", ")));
}

std::vector<std::string> stage_names() {
  std::vector<std::string> out;
  for (const auto& [s, name] : kStages) out.emplace_back(name);
  return out;
}

bool trains_denoiser(Stage stage) {
  return stage == Stage::TwoD || stage == Stage::MultiView || stage == Stage::Mdm3d;
}

void TrainerConfig::check() const {
  const TrainerConfig& c = *this;
  if (!c.text_encoder.empty()) {
    M23_CHECK(nn::parse_clip_spec(c.text_encoder, nullptr, nullptr),
              "trainer: text encoder '{}': clip:WEIGHTS or clip-pooled:WEIGHTS", c.text_encoder);
    M23_CHECK(c.word_vectors.empty(),
              "trainer: word vectors ({}) and a CLIP text encoder ({}) are both given", c.word_vectors,
              c.text_encoder);
  }
  M23_CHECK(trains_denoiser(c.stage), "trainer: stage must be 2d, mv or mdm3d, got '{}'", to_string(c.stage));
  M23_CHECK(c.views >= 2 && c.views <= 16, "trainer: views must be in [2, 16], got {}", c.views);
  M23_CHECK(c.batch >= 1 && c.min_frames >= 2 && c.max_frames >= c.min_frames,
            "trainer: batch {} and frames {}..{} are not valid", c.batch, c.min_frames, c.max_frames);
  M23_CHECK(c.min_clip_frames >= 2, "trainer: the shortest clip kept ({} frames) must be at least 2 frames",
            c.min_clip_frames);
  M23_CHECK(std::isfinite(c.lr) && std::isfinite(c.weight_decay) && c.lr > 0 && c.weight_decay >= 0 &&
                c.ema_decay >= 0 && c.ema_decay < 1 && c.dropout >= 0 && c.dropout < 1,
            "trainer: lr {} weight decay {} EMA decay {} dropout {} are not valid", c.lr, c.weight_decay,
            c.ema_decay, c.dropout);
  M23_CHECK(c.view_dropout >= 0 && c.view_dropout < 1 && c.warmup_steps >= 0,
            "trainer: view dropout {} must be in [0, 1) and warm-up steps {} >= 0", c.view_dropout,
            c.warmup_steps);
  M23_CHECK(c.video_fraction >= 0 && c.video_fraction <= 1 && c.min_confidence >= 0 && c.min_confidence < 1,
            "trainer: video fraction {} must be in [0, 1] and the minimum confidence {} in [0, 1)",
            c.video_fraction, c.min_confidence);
  M23_CHECK(std::isfinite(c.foot_contact) && c.foot_contact >= 0 && std::isfinite(c.foot_velocity) &&
                c.foot_velocity >= 0 &&
                ((c.foot_contact == 0 && c.foot_velocity == 0) || c.stage != Stage::Mdm3d),
            "trainer: the foot-contact and foot-velocity weights ({}, {}) must be >= 0, and 0 for the mdm3d "
            "stage (its features are not views)",
            c.foot_contact, c.foot_velocity);
  (void)nn::DenoiserConfig::preset(c.model, false);  // names the known presets
}

int64_t stage_channels(Stage stage) { return stage == Stage::Mdm3d ? kFeatureChannels : kChannels; }

double stage_fps(Stage stage) { return stage == Stage::Mdm3d ? kFeatureFps : data::kBatchFps; }

nn::DenoiserConfig model_config(const TrainerConfig& config, float dropout) {
  nn::DenoiserConfig mc = nn::DenoiserConfig::preset(config.model, config.stage == Stage::MultiView);
  mc.channels = stage_channels(config.stage);
  mc.dropout = dropout;
  mc.view_dropout = dropout > 0 ? config.view_dropout : 0.0f;  // training only, as the other dropouts
  if (mc.dim < 512) mc.text_dim = mc.dim;  // the small model's text encoder is as wide as it
  std::string weights;
  nn::ClipTextEncoder::Output out;
  if (nn::parse_clip_spec(config.text_encoder, &weights, &out)) {  // CLIP's width (or projection)
    const nn::ClipTextConfig& cc = nn::shared_clip_model(weights)->config();
    mc.text_dim = out == nn::ClipTextEncoder::Output::Tokens ? cc.width : cc.embed_dim;
  }
  return mc;
}

std::string TrainerConfig::to_json() const {
  return json{{"stage", to_string(stage)},
              {"model", model},
              {"views", views},
              {"batch", batch},
              {"min_frames", min_frames},
              {"min_clip_frames", min_clip_frames},
              {"max_frames", max_frames},
              {"whole_clips", whole_clips},
              {"lr", lr},
              {"warmup_steps", warmup_steps},
              {"weight_decay", weight_decay},
              {"ema_decay", ema_decay},
              {"dropout", dropout},
              {"view_dropout", view_dropout},
              {"init_ema", init_ema},
              {"train_text", train_text},
              {"root_from_2d", root_from_2d},
              {"foot_contact", foot_contact},
              {"foot_velocity", foot_velocity},
              {"seed", seed},
              {"stats_batches", stats_batches},
              {"word_vectors", word_vectors},
              {"max_words", max_words},
              {"text_encoder", text_encoder},
              {"clip_vocab", clip_vocab},
              {"video_fraction", video_fraction},
              {"min_confidence", min_confidence},
              {"data", data},
              {"data2d", data2d},
              {"split", split},
              {"init", init},
              {"clips3d", clips3d},
              {"clips2d", clips2d},
              {"data_id", data_id},
              {"licences", licences}}
      .dump();
}

namespace {

// TrainerConfig::from_json without its translation of the JSON library's exceptions.
TrainerConfig trainer_config_from_json(const std::string& text) {
  const json j = json::parse(text);
  const std::string w = "trainer config";
  TrainerConfig c;
  c.stage = parse_stage(json_get<std::string>(j, "stage", w));
  c.model = json_get<std::string>(j, "model", w);
  c.views = json_get<int>(j, "views", w);
  c.batch = json_get<int64_t>(j, "batch", w);
  c.min_frames = json_get<int64_t>(j, "min_frames", w);
  c.max_frames = json_get<int64_t>(j, "max_frames", w);
  c.min_clip_frames =
      json_or<int64_t>(j, "min_clip_frames", c.min_frames, w);  // before it: every short clip left out
  c.lr = json_get<double>(j, "lr", w);
  c.weight_decay = json_get<double>(j, "weight_decay", w);
  c.ema_decay = json_get<double>(j, "ema_decay", w);
  c.dropout = json_get<float>(j, "dropout", w);
  // Absent from the checkpoints before issue 13's switches: the behaviour they were trained with.
  c.whole_clips = json_or<bool>(j, "whole_clips", false, w);
  c.warmup_steps = json_or<int64_t>(j, "warmup_steps", 0, w);
  c.view_dropout = json_or<float>(j, "view_dropout", 0.0f, w);
  c.init_ema = json_or<bool>(j, "init_ema", false, w);
  c.train_text = json_or<bool>(j, "train_text", false, w);
  c.root_from_2d = json_or<bool>(j, "root_from_2d", false, w);
  c.foot_contact = json_or<double>(j, "foot_contact", 0.0, w);
  c.foot_velocity = json_or<double>(j, "foot_velocity", 0.0, w);
  c.seed = json_get<uint64_t>(j, "seed", w);
  c.stats_batches = json_get<int64_t>(j, "stats_batches", w);
  c.word_vectors = json_or<std::string>(j, "word_vectors", "", w);
  c.max_words = json_or<int64_t>(j, "max_words", 0, w);
  c.text_encoder = json_or<std::string>(j, "text_encoder", "", w);
  c.clip_vocab = json_or<std::string>(j, "clip_vocab", "", w);
  // Absent from the checkpoints of the trainer before video data: 3D data only.
  c.video_fraction = json_or<double>(j, "video_fraction", 0.0, w);
  c.min_confidence = json_or<double>(j, "min_confidence", kMinConfidence, w);
  c.data = json_or<std::string>(j, "data", "", w);
  c.data2d = json_or<std::string>(j, "data2d", "", w);
  c.split = json_or<std::string>(j, "split", "train", w);
  c.init = json_or<std::string>(j, "init", "", w);
  c.clips3d = json_or<int64_t>(j, "clips3d", 0, w);
  c.clips2d = json_or<int64_t>(j, "clips2d", 0, w);
  c.data_id = json_or<std::string>(j, "data_id", "", w);
  c.licences =
      json_or<std::vector<std::string>>(j, "licences", {}, w);  // absent before licences were recorded
  c.check();
  return c;
}

}  // namespace

TrainerConfig TrainerConfig::from_json(const std::string& text) {
  // Every malformed value (not JSON, a key of the wrong type) is an Error saying so, never the JSON
  // library's own exception.
  try {
    return trainer_config_from_json(text);
  } catch (const json::exception& e) {
    throw Error(fmt::format("trainer config: {}", e.what()));
  }
}

std::shared_ptr<nn::TextEncoder> make_text_encoder(const TrainerConfig& config, const text::Vocabulary& vocab,
                                                   const nn::DenoiserConfig& model, float dropout,
                                                   Generator& gen, std::shared_ptr<Generator> dropout_gen) {
  std::string weights;
  nn::ClipTextEncoder::Output out;
  if (nn::parse_clip_spec(config.text_encoder, &weights, &out)) {
    M23_CHECK(!config.clip_vocab.empty(),
              "text encoder {}: CLIP's vocabulary file is not given (--clip-vocab)", config.text_encoder);
    auto enc = std::make_shared<nn::ClipTextEncoder>(
        nn::shared_clip_model(weights), std::make_shared<text::ClipTokenizer>(config.clip_vocab), out);
    M23_CHECK(enc->dim() == model.text_dim, "text encoder {}: {} features, the denoiser takes {}",
              config.text_encoder, enc->dim(), model.text_dim);
    return enc;
  }
  const nn::TextEncoderConfig tc = text_config_for(model, dropout);
  if (config.word_vectors.empty())
    return std::make_shared<nn::LearnedTextEncoder>(vocab, tc, gen, dropout_gen);
  const nn::WordVectors wv = nn::read_word_vectors(config.word_vectors, config.max_words);
  return std::make_shared<nn::GloveTextEncoder>(vocab, wv, tc, gen, dropout_gen);
}

nn::TextEncoderConfig text_config_for(const nn::DenoiserConfig& model, float dropout) {
  nn::TextEncoderConfig t;
  t.dim = model.text_dim;
  t.dropout = dropout;
  if (model.dim < 512) {
    t.heads = 4;
    t.ff = 2 * model.text_dim;
    t.layers = 1;
  }
  return t;
}

void apply_trainable(const TrainerConfig& config, nn::Denoiser& model, nn::TextEncoder& text) {
  model.set_trainable(true);
  text.set_trainable(true);
  if (config.stage != Stage::MultiView || config.init.empty())
    return;  // from scratch (w/o pretrain): everything
  model.freeze_base(config.train_text);
  text.set_trainable(config.train_text);
}

void merge_licences(std::vector<std::string>& into, const std::vector<std::string>& more) {
  for (const std::string& l : more)
    if (!l.empty() && std::find(into.begin(), into.end(), l) == into.end()) into.push_back(l);
}

}  // namespace m23::pipeline
