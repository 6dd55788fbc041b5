#include "pipeline/trained_model.h"

#include "nn/models/clip_text_encoder.h"
#include "nn/modules/checkpoint.h"
#include "pipeline/checkpoint_meta.h"
#include "pipeline/published.h"
#include "tensor/error.h"

namespace m23::pipeline {

using detail::json;

TrainerConfig read_trainer_config(const std::filesystem::path& checkpoint) {
  return detail::read_trainer_meta(checkpoint).cfg;
}

namespace {

// The denoiser and text encoder of a checkpoint's run, built as the trainer builds them (dropout 0),
// with `state` holding them under the checkpoint's names (denoiser children + "text").
TrainedModel build_trained(const detail::TrainerMeta& m, nn::Module& state) {
  TrainedModel out;
  out.config = m.cfg;
  out.stats = m.stats;
  const nn::DenoiserConfig mc = model_config(m.cfg, 0);
  Generator g(0);
  out.model = std::make_shared<nn::Denoiser>(mc, g);
  out.text = make_text_encoder(m.cfg, m.vocab, mc, 0, g);
  for (const auto& [name, child] : out.model->children()) state.register_module(name, child);
  state.register_module("text", out.text);
  return out;
}

}  // namespace

TrainedModel load_trained(const std::filesystem::path& checkpoint, bool ema, const LoadOverrides& text) {
  if (is_published_checkpoint(checkpoint)) return load_published(checkpoint, text);
  M23_CHECK(text.stats.empty() && text.heads == 0,
            "{}: an m23 checkpoint records its channel statistics and heads: --stats and --heads are for "
            "published checkpoints",
            checkpoint.string());
  detail::TrainerMeta m = detail::read_trainer_meta(checkpoint);
  if (!text.text_encoder.empty()) {
    nn::ClipTextEncoder::Output want, have;
    M23_CHECK(nn::parse_clip_spec(text.text_encoder, nullptr, &want),
              "--text-encoder {}: clip:WEIGHTS or clip-pooled:WEIGHTS", text.text_encoder);
    M23_CHECK(!m.cfg.text_encoder.empty(),
              "{}: trained with m23's own text encoder; --text-encoder {} does not apply",
              checkpoint.string(), text.text_encoder);
    M23_CHECK(nn::parse_clip_spec(m.cfg.text_encoder, nullptr, &have) && want == have,
              "{}: trained with {}, not a {} text encoder", checkpoint.string(), m.cfg.text_encoder,
              text.text_encoder.substr(0, text.text_encoder.find(':')));
    m.cfg.text_encoder = text.text_encoder;
  }
  if (!text.clip_vocab.empty()) {
    M23_CHECK(!m.cfg.text_encoder.empty(),
              "{}: trained with m23's own text encoder; --clip-vocab does not apply", checkpoint.string());
    m.cfg.clip_vocab = text.clip_vocab;
  }
  nn::Module state("TrainState");
  TrainedModel out = build_trained(m, state);
  if (m.exported) {
    // An exported file holds one set of weights (the EMA's, or the raw ones, as exported).
    out.step = nn::load_checkpoint(checkpoint, state).step;
  } else {
    // The EMA covers the trainable parameters of the run (frozen as in training); the rest are the
    // model's own.
    apply_trainable(m.cfg, *out.model, *out.text);
    nn::EMA averaged(state, 0.5);
    nn::CheckpointExtras ex;
    if (ema) ex.ema = &averaged;
    const nn::CheckpointInfo info = nn::load_checkpoint(checkpoint, state, ex);
    if (ema) averaged.copy_to(state);
    out.step = info.step;
  }
  out.model->eval();
  out.text->eval();
  out.model->set_trainable(false);
  out.text->set_trainable(false);
  return out;
}

void export_trained(const std::filesystem::path& checkpoint, const std::filesystem::path& out, bool ema,
                    const std::vector<std::string>& add_licences) {
  const detail::TrainerMeta m = detail::read_trainer_meta(checkpoint);
  M23_CHECK(!m.exported, "export: {} is already an exported model (weights only)", checkpoint.string());
  const TrainedModel tm = load_trained(checkpoint, ema);
  nn::Module state("TrainState");
  for (const auto& [name, child] : tm.model->children()) state.register_module(name, child);
  state.register_module("text", tm.text);
  json meta = m.raw;
  meta["exported"] = true;
  if (!add_licences.empty()) {
    TrainerConfig cfg = m.cfg;
    merge_licences(cfg.licences, add_licences);
    meta["trainer"] = json::parse(cfg.to_json());
  }
  meta["weights"] = ema ? "ema" : "raw";
  nn::CheckpointInfo info;
  info.step = tm.step;
  info.config = meta.dump();
  nn::save_checkpoint(out, state, info);
}

}  // namespace m23::pipeline
