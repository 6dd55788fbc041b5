#include "pipeline/trainer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "nn/models/word_vectors.h"
#include "nn/modules/checkpoint.h"
#include "pipeline/batch_source.h"
#include "pipeline/checkpoint_meta.h"
#include "pipeline/features3d.h"
#include "tensor/error.h"
#include "tensor/hash.h"
#include "tensor/ops.h"

namespace m23::pipeline {
namespace {

using detail::json;

// The names and lengths of the clips, hashed (FNV-1a 64, hex).
std::string data_fingerprint(const TrainData& d) {
  uint64_t h = kFnv1aOffset;
  auto add = [&](const std::string& s) { h = fnv1a("\xff", fnv1a(s, h)); };  // 0xff: a separator no name has
  add("3d");
  for (const data::Clip3D& c : d.clips3d) add(fmt::format("{}:{}", c.name, c.joints.frames));
  add("2d");
  for (const data::Clip2D& c : d.clips2d)
    add(fmt::format("{}:{}", c.name, c.keypoints.xy.defined() ? c.keypoints.xy.size(0) : 0));
  return fmt::format("{:016x}", h);
}

}  // namespace

Trainer::Trainer(const TrainerConfig& config, const TrainData& data, text::Vocabulary vocab,
                 ChannelStats stats)
    : cfg_(config),
      vocab_(std::move(vocab)),
      stats_(std::move(stats)),
      schedule_(diffusion::make_schedule()),
      init_gen_(config.seed),
      gen_(config.seed + 1),
      dropout_gen_(std::make_shared<Generator>(config.seed + 2)) {
  cfg_.check();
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
  source_ = make_batch_source(cfg_, data);
}

ViewBatch Trainer::batch_views(int64_t index, Generator& gen) const { return source_->batch(index, gen); }

int64_t Trainer::clips_left_out() const { return source_->left_out(); }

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
            "trainer: the mdm3d stage trains from scratch; it takes no initial checkpoint ({})",
            init.string());
  if (!init.empty()) {
    detail::TrainerMeta m = detail::read_trainer_meta(init);
    M23_CHECK(m.cfg.stage == Stage::TwoD, "trainer: {} is a {} checkpoint; the {} stage starts from a 2d one",
              init.string(), to_string(m.cfg.stage), to_string(cfg_.stage));
    M23_CHECK(m.cfg.model == cfg_.model, "trainer: {} is a '{}' model, this run is '{}'", init.string(),
              m.cfg.model, cfg_.model);
    // The text encoder is the checkpoint's, so are its word vectors.
    cfg_.word_vectors = m.cfg.word_vectors;
    cfg_.max_words = m.cfg.max_words;
    cfg_.text_encoder = m.cfg.text_encoder;
    cfg_.clip_vocab = m.cfg.clip_vocab;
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
  const std::optional<ChannelStats> exact = init.empty() ? source_->exact_stats() : std::nullopt;
  if (exact) {
    stats_ = *exact;  // mdm3d: HumanML3D's Mean/Std of the clips' feature rows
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
  detail::TrainerMeta m = detail::read_trainer_meta(checkpoint);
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

void Trainer::set_data_parallel(DataParallel dp) {
  M23_CHECK(dp.size >= 1 && dp.rank >= 0 && dp.rank < dp.size, "trainer: rank {} of {}", dp.rank, dp.size);
  M23_CHECK(cfg_.batch % dp.size == 0,
            "trainer: a batch of {} does not divide over {} ranks (give --batch a multiple of {})",
            cfg_.batch, dp.size, dp.size);
  M23_CHECK(dp.size == 1 || (dp.reduce_gradients && dp.sum), "trainer: {} ranks need the reduction functions",
            dp.size);
  dp_ = std::move(dp);
}

std::vector<Tensor> Trainer::trainable() const {
  std::vector<Tensor> out;
  for (auto& [name, p] : trainable_parameters(*model_, *text_)) out.push_back(p);
  return out;
}

namespace {
uint64_t mix(uint64_t x) {  // splitmix64's finaliser
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
}  // namespace

StepStats Trainer::step() {
  optim_->set_lr(nn::warmup_lr(step_, cfg_.lr, cfg_.warmup_steps));
  const ViewBatch vb = batch_views(step_, gen_);
  TrainContext ctx{*model_, *text_, schedule_, stats_, *optim_, gen_};
  TrainStepOptions opt;
  opt.foot_contact = cfg_.foot_contact;
  opt.foot_velocity = cfg_.foot_velocity;
  if (dp_.size > 1) {
    opt.shard = dp_.rank;
    opt.shards = dp_.size;
    ctx.reduce_gradients = dp_.reduce_gradients;
    ctx.grad_ready = dp_.grad_ready;
    *dropout_gen_ = Generator(
        mix(mix(mix(cfg_.seed + 2) ^ static_cast<uint64_t>(step_)) ^ static_cast<uint64_t>(dp_.rank)));
  }
  StepStats s = train_step(ctx, vb, opt);
  if (dp_.size > 1) s.loss = dp_.sum(s.loss);
  // The EMA's warm-up: an average over about the last (step / 10) steps early in a run, so that a
  // short run's EMA weights are not its initial ones; ema_decay from step ~10 / (1 - decay) on.
  const double decay = std::min(cfg_.ema_decay, (1.0 + double(step_)) / (10.0 + double(step_)));
  ema_->update(*state_module(), decay);
  ++step_;
  return s;
}

void Trainer::save(const std::filesystem::path& path) const {
  const json meta = detail::trainer_meta(cfg_, vocab_, stats_, model_->config().str());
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
