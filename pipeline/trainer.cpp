#include "pipeline/trainer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nn/checkpoint.h"
#include "nn/word_vectors.h"
#include "pipeline/features3d.h"
#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::pipeline {
namespace {

using json = nlohmann::json;

constexpr const char* kFormat = "m23-trainer-1";
// The video stream's seed is the run's plus this, so that its crops are not drawn with the same
// Philox words as the 3D stream's.
constexpr uint64_t kVideoSeedOffset = 0x2d;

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

Tensor channel_tensor(const std::vector<float>& v, int64_t channels, const std::string& where) {
  M23_CHECK(v.size() == static_cast<size_t>(channels), "{}: expected {} values, got {}", where, channels,
            v.size());
  return Tensor::from_data({channels}, v.data());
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
  const int64_t C = stage_channels(m.cfg.stage);
  m.stats.mean =
      channel_tensor(get<std::vector<float>>(j, "channel_mean", where), C, where + ": channel_mean");
  m.stats.std = channel_tensor(get<std::vector<float>>(j, "channel_std", where), C, where + ": channel_std");
  m.exported = j.value("exported", false);
  m.raw = j;
  return m;
}

// The names and lengths of the clips, hashed (FNV-1a 64, hex).
std::string data_fingerprint(const TrainData& d) {
  uint64_t h = 0xcbf29ce484222325ULL;
  auto add = [&](const std::string& s) {
    for (char c : s) h = (h ^ static_cast<uint8_t>(c)) * 0x100000001b3ULL;
    h = (h ^ 0xffu) * 0x100000001b3ULL;  // a separator no name has
  };
  add("3d");
  for (const data::Clip3D& c : d.clips3d) add(fmt::format("{}:{}", c.name, c.joints.frames));
  add("2d");
  for (const data::Clip2D& c : d.clips2d)
    add(fmt::format("{}:{}", c.name, c.keypoints.xy.defined() ? c.keypoints.xy.size(0) : 0));
  return fmt::format("{:016x}", h);
}

Tensor pad_frames(const Tensor& x, int64_t F) {
  if (x.size(3) == F) return x;
  return concat({x, Tensor::zeros({x.size(0), x.size(1), x.size(2), F - x.size(3)})}, 3);
}

// A 3D batch and a video batch as one (3D samples first), padded to the longer. The result has no
// cameras: only the multi-view stage's world noise needs them, and that stage has no video data.
ViewBatch concat_views(const ViewBatch& a, const ViewBatch& b) {
  M23_CHECK(a.x0.size(1) == b.x0.size(1), "trainer: mixing batches of {} and {} views", a.x0.size(1),
            b.x0.size(1));
  const int64_t F = std::max(a.x0.size(3), b.x0.size(3));
  ViewBatch out;
  out.x0 = concat({pad_frames(a.x0, F), pad_frames(b.x0, F)}, 0);
  out.frame_mask = concat({pad_frames(a.frame_mask, F), pad_frames(b.frame_mask, F)}, 0);
  out.loss_mask = concat({pad_frames(a.loss_mask, F), pad_frames(b.loss_mask, F)}, 0);
  out.cam = concat({a.cam, b.cam}, 0);
  for (const ViewBatch* v : {&a, &b}) {
    out.box_sizes.insert(out.box_sizes.end(), v->box_sizes.begin(), v->box_sizes.end());
    out.lengths.insert(out.lengths.end(), v->lengths.begin(), v->lengths.end());
    out.captions.insert(out.captions.end(), v->captions.begin(), v->captions.end());
  }
  out.projection = a.projection;
  return out;
}

data::BatchOptions batch_options(const TrainerConfig& c) {
  data::BatchOptions o;
  o.batch_size = c.batch;
  o.min_frames = c.min_frames;
  o.max_frames = c.max_frames;
  o.whole_clips = c.whole_clips;
  o.seed = c.seed;
  o.prefetch = 0;  // batches by index (Batcher3D::batch), so a resumed run sees the same stream
  return o;
}

void check_config(const TrainerConfig& c) {
  M23_CHECK(trains_denoiser(c.stage), "trainer: stage must be 2d, mv or mdm3d, got '{}'", to_string(c.stage));
  M23_CHECK(c.views >= 2 && c.views <= 16, "trainer: views must be in [2, 16], got {}", c.views);
  M23_CHECK(c.batch >= 1 && c.min_frames >= 2 && c.max_frames >= c.min_frames,
            "trainer: batch {} and frames {}..{} are not valid", c.batch, c.min_frames, c.max_frames);
  M23_CHECK(c.lr > 0 && c.weight_decay >= 0 && c.ema_decay >= 0 && c.ema_decay < 1 && c.dropout >= 0 &&
                c.dropout < 1,
            "trainer: lr {} weight decay {} EMA decay {} dropout {} are not valid", c.lr, c.weight_decay,
            c.ema_decay, c.dropout);
  M23_CHECK(c.view_dropout >= 0 && c.view_dropout < 1 && c.warmup_steps >= 0,
            "trainer: view dropout {} must be in [0, 1) and warm-up steps {} >= 0", c.view_dropout,
            c.warmup_steps);
  M23_CHECK(c.video_fraction >= 0 && c.video_fraction <= 1 && c.min_confidence >= 0 && c.min_confidence < 1,
            "trainer: video fraction {} must be in [0, 1] and the minimum confidence {} in [0, 1)",
            c.video_fraction, c.min_confidence);
  (void)nn::DenoiserConfig::preset(c.model, false);  // names the known presets
}

}  // namespace

int64_t stage_channels(Stage stage) { return stage == Stage::Mdm3d ? kFeatureChannels : kChannels; }

double stage_fps(Stage stage) { return stage == Stage::Mdm3d ? kFeatureFps : data::kBatchFps; }

nn::DenoiserConfig model_config(const TrainerConfig& config, float dropout) {
  nn::DenoiserConfig mc = nn::DenoiserConfig::preset(config.model, config.stage == Stage::MultiView);
  mc.channels = stage_channels(config.stage);
  mc.dropout = dropout;
  mc.view_dropout = dropout > 0 ? config.view_dropout : 0.0f;  // training only, as the other dropouts
  if (mc.dim < 512) mc.text_dim = mc.dim;  // the small model's text encoder is as wide as it
  return mc;
}

std::string TrainerConfig::to_json() const {
  return json{{"stage", to_string(stage)},
              {"model", model},
              {"views", views},
              {"batch", batch},
              {"min_frames", min_frames},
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
              {"seed", seed},
              {"stats_batches", stats_batches},
              {"word_vectors", word_vectors},
              {"max_words", max_words},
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

TrainerConfig TrainerConfig::from_json(const std::string& text) {
  const json j = json::parse(text);
  const std::string w = "trainer config";
  TrainerConfig c;
  c.stage = parse_stage(get<std::string>(j, "stage", w));
  c.model = get<std::string>(j, "model", w);
  c.views = get<int>(j, "views", w);
  c.batch = get<int64_t>(j, "batch", w);
  c.min_frames = get<int64_t>(j, "min_frames", w);
  c.max_frames = get<int64_t>(j, "max_frames", w);
  c.lr = get<double>(j, "lr", w);
  c.weight_decay = get<double>(j, "weight_decay", w);
  c.ema_decay = get<double>(j, "ema_decay", w);
  c.dropout = get<float>(j, "dropout", w);
  // Absent from the checkpoints before issue 13's switches: the behaviour they were trained with.
  c.whole_clips = j.value("whole_clips", false);
  c.warmup_steps = j.value("warmup_steps", int64_t{0});
  c.view_dropout = j.value("view_dropout", 0.0f);
  c.init_ema = j.value("init_ema", false);
  c.train_text = j.value("train_text", false);
  c.root_from_2d = j.value("root_from_2d", false);
  c.seed = get<uint64_t>(j, "seed", w);
  c.stats_batches = get<int64_t>(j, "stats_batches", w);
  c.word_vectors = j.value("word_vectors", std::string());
  c.max_words = j.value("max_words", int64_t{0});
  // Absent from the checkpoints of the trainer before video data: 3D data only.
  c.video_fraction = j.value("video_fraction", 0.0);
  c.min_confidence = j.value("min_confidence", kMinConfidence);
  c.data = j.value("data", std::string());
  c.data2d = j.value("data2d", std::string());
  c.split = j.value("split", std::string("train"));
  c.init = j.value("init", std::string());
  c.clips3d = j.value("clips3d", int64_t{0});
  c.clips2d = j.value("clips2d", int64_t{0});
  c.data_id = j.value("data_id", std::string());
  c.licences = j.value("licences", std::vector<std::string>());  // absent before licences were recorded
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

void apply_trainable(const TrainerConfig& config, nn::Denoiser& model, nn::TextEncoder& text) {
  model.set_trainable(true);
  text.set_trainable(true);
  if (config.stage != Stage::MultiView || config.init.empty())
    return;  // from scratch (w/o pretrain): everything
  model.freeze_base(config.train_text);
  text.set_trainable(config.train_text);
}

TrainerConfig read_trainer_config(const std::filesystem::path& checkpoint) {
  return read_meta(checkpoint).cfg;
}

Trainer::Trainer(const TrainerConfig& config, const TrainData& data, text::Vocabulary vocab,
                 ChannelStats stats)
    : cfg_(config),
      vocab_(std::move(vocab)),
      stats_(std::move(stats)),
      schedule_(diffusion::make_schedule()),
      init_gen_(config.seed),
      gen_(config.seed + 1),
      dropout_gen_(std::make_shared<Generator>(config.seed + 2)) {
  check_config(cfg_);
  const bool has3 = !data.clips3d.empty(), has2 = !data.clips2d.empty();
  M23_CHECK(has3 || has2, "trainer: no training clips (3D clips, 2D video clips or both)");
  M23_CHECK(cfg_.stage == Stage::TwoD || !has2, "trainer: the {} stage trains on 3D clips only ({})",
            to_string(cfg_.stage),
            cfg_.stage == Stage::MultiView ? "video keypoints have no cameras for its views"
                                           : "video keypoints have no HumanML3D features");
  const std::string id = data_fingerprint(data);
  M23_CHECK(cfg_.data_id.empty() || cfg_.data_id == id,
            "trainer: these clips ({} 3D, {} 2D) are not the ones the run was trained on ({} 3D, {} 2D; "
            "fingerprint {} vs {}): it would not continue bit for bit",
            data.clips3d.size(), data.clips2d.size(), cfg_.clips3d, cfg_.clips2d, id, cfg_.data_id);
  cfg_.data_id = id;
  cfg_.clips3d = static_cast<int64_t>(data.clips3d.size());
  cfg_.clips2d = static_cast<int64_t>(data.clips2d.size());
  if (!has2) cfg_.video_fraction = 0;
  if (!has3) cfg_.video_fraction = 1;
  const int64_t n2 = std::llround(cfg_.video_fraction * static_cast<double>(cfg_.batch)),
                n3 = cfg_.batch - n2;
  M23_CHECK((n3 >= 1 || !has3) && (n2 >= 1 || !has2),
            "trainer: a batch of {} with video fraction {} has {} 3D and {} video samples; with both kinds "
            "of data each needs at least one",
            cfg_.batch, cfg_.video_fraction, n3, n2);
  data::BatchOptions o = batch_options(cfg_);
  if (cfg_.stage == Stage::Mdm3d) {
    features_ = std::make_unique<FeatureBatcher>(data.clips3d, o);
    M23_CHECK(features_->clips() > 0,
              "trainer: no 3D clip has at least {} feature rows at 20 fps ({} dropped)", cfg_.min_frames,
              features_->dropped_short());
  } else if (has3) {
    o.batch_size = n3;
    batcher3d_ = std::make_unique<data::Batcher3D>(data.clips3d, o);
    M23_CHECK(batcher3d_->clips() > 0,
              "trainer: no 3D clip is at least {} frames long at 30 fps ({} dropped)", cfg_.min_frames,
              batcher3d_->dropped_short());
  }
  if (has2) {
    o.batch_size = n2;
    o.seed = cfg_.seed + kVideoSeedOffset;
    batcher2d_ = std::make_unique<data::Batcher2D>(data.clips2d, o);
    M23_CHECK(batcher2d_->clips() > 0,
              "trainer: no 2D video clip is at least {} frames long at 30 fps ({} dropped)", cfg_.min_frames,
              batcher2d_->dropped_short());
  }
}

ViewBatch Trainer::batch_views(int64_t index, Generator& gen) const {
  if (features_) return features_->batch(index);
  const int V = cfg_.stage == Stage::MultiView ? cfg_.views : 1;
  if (!batcher2d_) return views_from_3d(batcher3d_->batch(index), V, gen);
  ViewBatch video = views_from_2d(batcher2d_->batch(index), cfg_.min_confidence);
  if (!batcher3d_) return video;
  return concat_views(views_from_3d(batcher3d_->batch(index), V, gen), video);
}

Trainer::~Trainer() = default;

void Trainer::build() {
  const nn::DenoiserConfig mc = model_config(cfg_, cfg_.dropout);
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

Trainer::Trainer(const TrainerConfig& config, const std::vector<data::Clip3D>& clips,
                 const std::filesystem::path& init)
    : Trainer(config, TrainData{clips, {}}, init) {}

Trainer::Trainer(const TrainerConfig& config, TrainData data, const std::filesystem::path& init)
    : Trainer(config, data, text::Vocabulary(), ChannelStats()) {
  M23_CHECK(cfg_.stage != Stage::Mdm3d || init.empty(),
            "trainer: the mdm3d stage trains from scratch; it takes no --init ({})", init.string());
  if (!init.empty()) {
    Meta m = read_meta(init);
    M23_CHECK(m.cfg.stage == Stage::TwoD,
              "trainer: --init {} is a {} checkpoint; the {} stage starts from a 2d one", init.string(),
              to_string(m.cfg.stage), to_string(cfg_.stage));
    M23_CHECK(m.cfg.model == cfg_.model, "trainer: {} is a '{}' model, this run is '{}'", init.string(),
              m.cfg.model, cfg_.model);
    // The text encoder is the checkpoint's, so are its word vectors.
    cfg_.word_vectors = m.cfg.word_vectors;
    cfg_.max_words = m.cfg.max_words;
    cfg_.init = std::filesystem::absolute(init).lexically_normal().string();
    merge_licences(cfg_.licences, m.cfg.licences);
    vocab_ = std::move(m.vocab);
    stats_ = std::move(m.stats);
    build();
    const auto state = state_module();
    nn::PartialLoadOptions po;
    po.ignore_unexpected = false;
    // The mv stage's frozen base: the EMA weights are what the 2D model samples with (and what the
    // MAS row measures); an exported 2D model holds one set of weights, which are then taken as
    // they are. A 2d fine-tune continues from the raw weights, as a resumed run would.
    const bool mv = cfg_.stage == Stage::MultiView;
    po.ema = mv && cfg_.init_ema && !m.exported;
    const nn::PartialLoadReport r = nn::load_checkpoint_partial(init, *state, po);
    for (const std::string& k : r.missing)
      M23_CHECK(mv && (k.find(".mv_") != std::string::npos || k.rfind("embed_cam.", 0) == 0 ||
                       k.rfind("root_process.", 0) == 0),
                "trainer: {} lacks '{}', which the 2D model has", init.string(), k);
    if (mv && cfg_.root_from_2d) model_->init_root_from_output();
    apply_trainable(cfg_, *model_, *text_);
  } else {
    std::vector<std::string> captions;
    for (const data::Clip3D& c : data.clips3d)
      for (const data::Caption& cap : c.captions) captions.push_back(cap.text);
    for (const data::Clip2D& c : data.clips2d)
      for (const data::Caption& cap : c.captions) captions.push_back(cap.text);
    vocab_ = text::Vocabulary::build(captions);
  }
  if (init.empty() && features_) {
    stats_ = features_->stats();  // HumanML3D's Mean/Std of the clips' feature rows
    build();
  } else if (init.empty()) {
    // Channel statistics from the first batches as the run sees them (3D clips through their own
    // cameras, video keypoints with their confidence mask).
    Generator g(cfg_.seed + 3);
    std::vector<Tensor> xs, masks, frames;
    for (int64_t i = 0; i < cfg_.stats_batches; ++i) {
      const ViewBatch vb = batch_views(i, g);
      xs.push_back(vb.x0);
      masks.push_back(vb.loss_mask);
      frames.push_back(vb.frame_mask);
    }
    int64_t F = 0;
    for (const Tensor& x : xs) F = std::max(F, x.size(3));
    for (size_t i = 0; i < xs.size(); ++i) {
      xs[i] = pad_frames(xs[i], F);
      masks[i] = pad_frames(masks[i], F);
      frames[i] = pad_frames(frames[i], F);
    }
    Tensor mask = concat(masks, 0).contiguous().clone();
    const Tensor fm = concat(frames, 0).contiguous();
    // A channel no sample has (a joint the video joint set lacks, with 2D data only) is estimated
    // over the valid frames (where it holds the root's 0) and then set to mean 0, std 1.
    const int64_t N = mask.size(0) * mask.size(1);
    std::vector<int> absent;
    for (int ch = 0; ch < kChannels; ++ch) {
      int64_t n = 0;
      for (int64_t r = 0; r < N; ++r)
        for (int64_t f = 0; f < F; ++f) n += mask.data()[(r * kChannels + ch) * F + f] != 0;
      if (n >= 2) continue;
      absent.push_back(ch);
      for (int64_t r = 0; r < N; ++r)
        for (int64_t f = 0; f < F; ++f)
          mask.data()[(r * kChannels + ch) * F + f] = fm.data()[(r / mask.size(1)) * F + f];
    }
    stats_ = ChannelStats::estimate(concat(xs, 0), mask);
    for (int ch : absent) {
      stats_.mean.data()[ch] = 0.f;
      stats_.std.data()[ch] = 1.f;
    }
    build();
  }
  optim_ = std::make_unique<nn::AdamW>(trainable_parameters(*model_, *text_),
                                       nn::AdamWOptions{.lr = cfg_.lr, .weight_decay = cfg_.weight_decay});
  ema_ = std::make_unique<nn::EMA>(*state_module(), cfg_.ema_decay);
}

std::unique_ptr<Trainer> Trainer::resume(const std::filesystem::path& checkpoint,
                                         const std::vector<data::Clip3D>& clips) {
  return resume(checkpoint, TrainData{clips, {}});
}

std::unique_ptr<Trainer> Trainer::resume(const std::filesystem::path& checkpoint, TrainData data) {
  Meta m = read_meta(checkpoint);
  M23_CHECK(!m.exported,
            "trainer: {} is an exported model (weights only, no optimizer state): it samples but "
            "cannot be resumed",
            checkpoint.string());
  std::unique_ptr<Trainer> t(new Trainer(m.cfg, data, std::move(m.vocab), std::move(m.stats)));
  t->build();
  apply_trainable(t->cfg_, *t->model_, *t->text_);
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
  optim_->set_lr(nn::warmup_lr(step_, cfg_.lr, cfg_.warmup_steps));
  const ViewBatch vb = batch_views(step_, gen_);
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
  const nn::DenoiserConfig mc = model_config(m.cfg, 0);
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

void merge_licences(std::vector<std::string>& into, const std::vector<std::string>& more) {
  for (const std::string& l : more)
    if (!l.empty() && std::find(into.begin(), into.end(), l) == into.end()) into.push_back(l);
}

void export_trained(const std::filesystem::path& checkpoint, const std::filesystem::path& out, bool ema,
                    const std::vector<std::string>& add_licences) {
  const Meta m = read_meta(checkpoint);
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
