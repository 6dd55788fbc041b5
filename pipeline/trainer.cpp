#include "pipeline/trainer.h"

#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nn/checkpoint.h"
#include "nn/word_vectors.h"
#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::pipeline {
namespace {

using json = nlohmann::json;
namespace ds = geometry::datasets;

constexpr const char* kFormat = "m23-trainer-1";

template <class T>
T get(const json& j, const char* key, const std::string& where) {
  M23_CHECK(j.contains(key), "{}: missing key '{}'", where, key);
  try {
    return j.at(key).get<T>();
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: key '{}': {}", where, key, e.what()));
  }
}

std::vector<float> floats(const Tensor& t) { return t.contiguous().to_vector(); }

Tensor tensor44(const std::vector<float>& v, const std::string& where) {
  M23_CHECK(v.size() == static_cast<size_t>(kChannels), "{}: expected {} values, got {}", where, kChannels,
            v.size());
  return Tensor::from_data({kChannels}, v.data());
}

struct Meta {
  TrainerConfig cfg;
  text::Vocabulary vocab;
  ChannelStats stats;
  bool exported = false;  // export_trained: the weights only (the EMA's), no optimizer or EMA state
  json raw;               // the whole metadata object
};

Meta read_meta(const std::filesystem::path& path) {
  const nn::CheckpointInfo info = nn::read_checkpoint_info(path);
  const std::string where = fmt::format("checkpoint {}", path.string());
  json j;
  try {
    j = json::parse(info.config);
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: the config metadata is not JSON: {}", where, e.what()));
  }
  M23_CHECK(j.value("format", "") == kFormat, "{}: not an m23 trainer checkpoint (format '{}')", where,
            j.value("format", ""));
  Meta m;
  m.cfg = TrainerConfig::from_json(get<json>(j, "trainer", where).dump());
  m.vocab = text::Vocabulary::from_text(get<std::string>(j, "vocabulary", where), where + " vocabulary");
  m.stats.mean = tensor44(get<std::vector<float>>(j, "channel_mean", where), where + ": channel_mean");
  m.stats.std = tensor44(get<std::vector<float>>(j, "channel_std", where), where + ": channel_std");
  m.exported = j.value("exported", false);
  m.raw = j;
  return m;
}

ds::BatchOptions batch_options(const TrainerConfig& c) {
  ds::BatchOptions o;
  o.batch_size = c.batch;
  o.min_frames = c.min_frames;
  o.max_frames = c.max_frames;
  o.seed = c.seed;
  o.prefetch = 0;  // batches by index (Batcher3D::batch), so a resumed run sees the same stream
  return o;
}

void check_config(const TrainerConfig& c) {
  M23_CHECK(c.stage == "2d" || c.stage == "mv", "trainer: stage must be 2d or mv, got '{}'", c.stage);
  M23_CHECK(c.views >= 2 && c.views <= 16, "trainer: views must be in [2, 16], got {}", c.views);
  M23_CHECK(c.batch >= 1 && c.min_frames >= 2 && c.max_frames >= c.min_frames,
            "trainer: batch {} and frames {}..{} are not valid", c.batch, c.min_frames, c.max_frames);
  M23_CHECK(c.lr > 0 && c.weight_decay >= 0 && c.ema_decay >= 0 && c.ema_decay < 1 && c.dropout >= 0 &&
                c.dropout < 1,
            "trainer: lr {} weight decay {} EMA decay {} dropout {} are not valid", c.lr, c.weight_decay,
            c.ema_decay, c.dropout);
  (void)nn::DenoiserConfig::preset(c.model, false);  // names the known presets
}

}  // namespace

std::string TrainerConfig::to_json() const {
  return json{{"stage", stage},
              {"model", model},
              {"views", views},
              {"batch", batch},
              {"min_frames", min_frames},
              {"max_frames", max_frames},
              {"lr", lr},
              {"weight_decay", weight_decay},
              {"ema_decay", ema_decay},
              {"dropout", dropout},
              {"seed", seed},
              {"stats_batches", stats_batches},
              {"word_vectors", word_vectors},
              {"max_words", max_words}}
      .dump();
}

TrainerConfig TrainerConfig::from_json(const std::string& text) {
  const json j = json::parse(text);
  const std::string w = "trainer config";
  TrainerConfig c;
  c.stage = get<std::string>(j, "stage", w);
  c.model = get<std::string>(j, "model", w);
  c.views = get<int>(j, "views", w);
  c.batch = get<int64_t>(j, "batch", w);
  c.min_frames = get<int64_t>(j, "min_frames", w);
  c.max_frames = get<int64_t>(j, "max_frames", w);
  c.lr = get<double>(j, "lr", w);
  c.weight_decay = get<double>(j, "weight_decay", w);
  c.ema_decay = get<double>(j, "ema_decay", w);
  c.dropout = get<float>(j, "dropout", w);
  c.seed = get<uint64_t>(j, "seed", w);
  c.stats_batches = get<int64_t>(j, "stats_batches", w);
  c.word_vectors = j.value("word_vectors", std::string());
  c.max_words = j.value("max_words", int64_t{0});
  check_config(c);
  return c;
}

std::shared_ptr<nn::TextEncoder> make_text_encoder(const TrainerConfig& config, const text::Vocabulary& vocab,
                                                   const nn::DenoiserConfig& model, float dropout,
                                                   Generator& gen, std::shared_ptr<Generator> dropout_gen) {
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

Trainer::Trainer(const TrainerConfig& config, const std::vector<ds::Clip3D>& clips, text::Vocabulary vocab,
                 ChannelStats stats)
    : cfg_(config),
      vocab_(std::move(vocab)),
      stats_(std::move(stats)),
      schedule_(diffusion::make_schedule()),
      init_gen_(config.seed),
      gen_(config.seed + 1),
      dropout_gen_(std::make_shared<Generator>(config.seed + 2)) {
  check_config(cfg_);
  batcher_ = std::make_unique<ds::Batcher3D>(clips, batch_options(cfg_));
  M23_CHECK(batcher_->clips() > 0, "trainer: no clip is at least {} frames long at 30 fps ({} dropped)",
            cfg_.min_frames, batcher_->dropped_short());
}

Trainer::~Trainer() = default;

void Trainer::build() {
  nn::DenoiserConfig mc = nn::DenoiserConfig::preset(cfg_.model, cfg_.stage == "mv");
  mc.dropout = cfg_.dropout;
  if (mc.dim < 512) mc.text_dim = mc.dim;  // the small model's text encoder is as wide as it
  model_ = std::make_shared<nn::Denoiser>(mc, init_gen_, dropout_gen_);
  text_ = make_text_encoder(cfg_, vocab_, mc, cfg_.dropout, init_gen_, dropout_gen_);
  model_->train();
  text_->train();
}

std::unique_ptr<nn::Module> Trainer::state_module() const {
  auto m = std::make_unique<nn::Module>("TrainState");
  for (const auto& [name, child] : model_->children()) m->register_module(name, child);
  m->register_module("text", text_);
  return m;
}

Trainer::Trainer(const TrainerConfig& config, const std::vector<ds::Clip3D>& clips,
                 const std::filesystem::path& init)
    : Trainer(config, clips, text::Vocabulary(), ChannelStats()) {
  if (cfg_.stage == "mv") {
    M23_CHECK(!init.empty(), "trainer: the mv stage starts from a 2D checkpoint (--init)");
    Meta m = read_meta(init);
    M23_CHECK(m.cfg.model == cfg_.model, "trainer: {} is a '{}' model, this run is '{}'", init.string(),
              m.cfg.model, cfg_.model);
    vocab_ = std::move(m.vocab);
    stats_ = std::move(m.stats);
    build();
    const auto state = state_module();
    nn::PartialLoadOptions po;
    po.ignore_unexpected = false;
    const nn::PartialLoadReport r = nn::load_checkpoint_partial(init, *state, po);
    for (const std::string& k : r.missing)
      M23_CHECK(k.find(".mv_") != std::string::npos || k.rfind("embed_cam.", 0) == 0 ||
                    k.rfind("root_process.", 0) == 0,
                "trainer: {} lacks '{}', which the 2D model has", init.string(), k);
    model_->freeze_base();
    text_->set_trainable(false);
  } else {
    M23_CHECK(init.empty(), "trainer: --init is for the mv stage");
    std::vector<std::string> captions;
    for (const ds::Clip3D& c : clips)
      for (const ds::Caption& cap : c.captions) captions.push_back(cap.text);
    vocab_ = text::Vocabulary::build(captions);
    // Channel statistics from the first batches, seen through their own cameras.
    Generator g(cfg_.seed + 3);
    std::vector<Tensor> xs, masks;
    for (int64_t i = 0; i < cfg_.stats_batches; ++i) {
      const ViewBatch vb = views_from_3d(batcher_->batch(i), 1, g);
      xs.push_back(vb.x0);
      masks.push_back(vb.loss_mask);
    }
    int64_t F = 0;
    for (const Tensor& x : xs) F = std::max(F, x.size(3));
    for (Tensor& x : xs)
      x = x.size(3) == F ? x : concat({x, Tensor::zeros({x.size(0), 1, kChannels, F - x.size(3)})}, 3);
    for (Tensor& m : masks)
      m = m.size(3) == F ? m : concat({m, Tensor::zeros({m.size(0), 1, kChannels, F - m.size(3)})}, 3);
    stats_ = ChannelStats::estimate(concat(xs, 0), concat(masks, 0));
    build();
  }
  optim_ = std::make_unique<nn::AdamW>(trainable_parameters(*model_, *text_),
                                       nn::AdamWOptions{.lr = cfg_.lr, .weight_decay = cfg_.weight_decay});
  ema_ = std::make_unique<nn::EMA>(*state_module(), cfg_.ema_decay);
}

std::unique_ptr<Trainer> Trainer::resume(const std::filesystem::path& checkpoint,
                                         const std::vector<ds::Clip3D>& clips) {
  Meta m = read_meta(checkpoint);
  M23_CHECK(!m.exported,
            "trainer: {} is an exported model (weights only, no optimizer state): it samples but "
            "cannot be resumed",
            checkpoint.string());
  std::unique_ptr<Trainer> t(new Trainer(m.cfg, clips, std::move(m.vocab), std::move(m.stats)));
  t->build();
  if (t->cfg_.stage == "mv") {
    t->model_->freeze_base();
    t->text_->set_trainable(false);
  }
  t->optim_ =
      std::make_unique<nn::AdamW>(trainable_parameters(*t->model_, *t->text_),
                                  nn::AdamWOptions{.lr = t->cfg_.lr, .weight_decay = t->cfg_.weight_decay});
  const auto state = t->state_module();
  t->ema_ = std::make_unique<nn::EMA>(*state, t->cfg_.ema_decay);
  nn::CheckpointExtras ex;
  ex.optim = t->optim_.get();
  ex.ema = t->ema_.get();
  ex.generators = {{"init", &t->init_gen_}, {"train", &t->gen_}, {"dropout", t->dropout_gen_.get()}};
  const nn::CheckpointInfo info = nn::load_checkpoint(checkpoint, *state, ex);
  t->step_ = info.step;
  return t;
}

StepStats Trainer::step() {
  const ds::Batch3D b = batcher_->batch(step_);
  const ViewBatch vb = views_from_3d(b, cfg_.stage == "mv" ? cfg_.views : 1, gen_);
  TrainContext ctx{*model_, *text_, schedule_, stats_, *optim_, gen_};
  const StepStats s = train_step(ctx, vb);
  // The EMA's warm-up: an average over about the last (step / 10) steps early in a run, so that a
  // short run's EMA weights are not its initial ones; ema_decay from step ~10 / (1 - decay) on.
  const double decay = std::min(cfg_.ema_decay, (1.0 + double(step_)) / (10.0 + double(step_)));
  ema_->update(*state_module(), decay);
  ++step_;
  return s;
}

namespace {

// The denoiser and text encoder of a checkpoint's run, built as the trainer builds them (dropout 0),
// with `state` holding them under the checkpoint's names (denoiser children + "text").
TrainedModel build_trained(const Meta& m, nn::Module& state) {
  TrainedModel out;
  out.config = m.cfg;
  out.stats = m.stats;
  nn::DenoiserConfig mc = nn::DenoiserConfig::preset(m.cfg.model, m.cfg.stage == "mv");
  mc.dropout = 0;
  if (mc.dim < 512) mc.text_dim = mc.dim;
  Generator g(0);
  out.model = std::make_shared<nn::Denoiser>(mc, g);
  out.text = make_text_encoder(m.cfg, m.vocab, mc, 0, g);
  for (const auto& [name, child] : out.model->children()) state.register_module(name, child);
  state.register_module("text", out.text);
  return out;
}

}  // namespace

TrainedModel load_trained(const std::filesystem::path& checkpoint, bool ema) {
  const Meta m = read_meta(checkpoint);
  nn::Module state("TrainState");
  TrainedModel out = build_trained(m, state);
  if (m.exported) {
    // An exported file holds one set of weights (the EMA's, or the raw ones, as exported).
    out.step = nn::load_checkpoint(checkpoint, state).step;
  } else {
    // The EMA covers the trainable parameters of the run (frozen as in training); the rest are the
    // model's own.
    if (m.cfg.stage == "mv") {
      out.model->freeze_base();
      out.text->set_trainable(false);
    }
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

void export_trained(const std::filesystem::path& checkpoint, const std::filesystem::path& out, bool ema) {
  const Meta m = read_meta(checkpoint);
  M23_CHECK(!m.exported, "export: {} is already an exported model (weights only)", checkpoint.string());
  const TrainedModel tm = load_trained(checkpoint, ema);
  nn::Module state("TrainState");
  for (const auto& [name, child] : tm.model->children()) state.register_module(name, child);
  state.register_module("text", tm.text);
  json meta = m.raw;
  meta["exported"] = true;
  meta["weights"] = ema ? "ema" : "raw";
  nn::CheckpointInfo info;
  info.step = tm.step;
  info.config = meta.dump();
  nn::save_checkpoint(out, state, info);
}

void Trainer::save(const std::filesystem::path& path) const {
  json meta = {{"format", kFormat},
               {"trainer", json::parse(cfg_.to_json())},
               {"vocabulary", vocab_.to_text()},
               {"channel_mean", floats(stats_.mean)},
               {"channel_std", floats(stats_.std)},
               {"denoiser", model_->config().str()}};
  nn::CheckpointInfo info;
  info.step = step_;
  info.config = meta.dump();
  nn::CheckpointExtras ex;
  ex.optim = optim_.get();
  ex.ema = ema_.get();
  Generator init = init_gen_, gen = gen_;
  ex.generators = {{"init", &init}, {"train", &gen}, {"dropout", dropout_gen_.get()}};
  nn::save_checkpoint(path, *state_module(), info, ex);
}

}  // namespace m23::pipeline
