#include "pipeline/evaluator.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "geometry/humanml3d.h"
#include "geometry/resample.h"
#include "nn/modules/checkpoint.h"
#include "pipeline/checkpoint_meta.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "text/t2m_tokens.h"
#include "text/tokenize.h"

namespace m23::pipeline {
namespace {

using detail::json;
constexpr const char* kFormat = "m23-t2m-evaluator-1";
constexpr int64_t kChunk = 64;    // rows per forward when embedding many
constexpr float kWordStd = 0.4f;  // the learned word table's init (GloVe 6B components: std ~0.4)

// The stats as a module so that they travel in the checkpoint (frozen, never optimised).
class StatsModule : public nn::Module {
 public:
  StatsModule(const Tensor& mean, const Tensor& stdv) : nn::Module("EvaluatorStats") {
    register_parameter("mean", mean.detach().clone());
    register_parameter("std", stdv.detach().clone());
    set_trainable(false);
  }
};

std::vector<float> floats(const Tensor& t) { return t.to_vector(); }

}  // namespace

// ---- config ----

nn::T2MEvaluatorConfig EvaluatorConfig::net() const {
  nn::T2MEvaluatorConfig c = nn::T2MEvaluatorConfig::original();
  if (size == "original") return c;
  if (size == "small") {
    c.movement_hidden = 256;
    c.movement_latent = 256;
    c.motion_hidden = 512;
    return c;
  }
  if (size == "tiny") {
    c.movement_hidden = 16;
    c.movement_latent = 16;
    c.motion_hidden = 16;
    c.text_word = 8;
    c.text_hidden = 16;
    c.coemb = 8;
    return c;
  }
  throw Error(fmt::format("evaluator size '{}': expected original, small or tiny", size));
}

std::string EvaluatorConfig::to_json() const {
  return json{{"size", size},
              {"batch", batch},
              {"min_frames", min_frames},
              {"max_frames", max_frames},
              {"lr", lr},
              {"margin", margin},
              {"seed", seed},
              {"data", data},
              {"split", split},
              {"clips", clips}}
      .dump();
}

EvaluatorConfig EvaluatorConfig::from_json(const std::string& text) {
  EvaluatorConfig c;
  json j;
  try {
    j = json::parse(text);
    const std::string w = "evaluator config";
    c.size = detail::json_get<std::string>(j, "size", w);
    c.batch = detail::json_get<int64_t>(j, "batch", w);
    c.min_frames = detail::json_get<int64_t>(j, "min_frames", w);
    c.max_frames = detail::json_get<int64_t>(j, "max_frames", w);
    c.lr = detail::json_get<double>(j, "lr", w);
    c.margin = detail::json_get<double>(j, "margin", w);
    c.seed = detail::json_get<uint64_t>(j, "seed", w);
    c.data = detail::json_or<std::string>(j, "data", "", w);
    c.split = detail::json_or<std::string>(j, "split", "train", w);
    c.clips = detail::json_or<int64_t>(j, "clips", 0, w);
  } catch (const json::exception& e) {
    throw Error(fmt::format("evaluator config: {}", e.what()));
  }
  (void)c.net();  // validates the size
  return c;
}

// ---- features ----

Tensor evaluator_features(const Tensor& joints, double fps) {
  M23_CHECK(joints.ndim() == 3 && joints.size(1) == 22 && joints.size(2) == 3,
            "evaluator_features: joints must be (F, 22, 3), got {}", joints.shape().str());
  M23_CHECK(fps > 0, "evaluator_features: fps {} must be > 0", fps);
  const Tensor j20 = std::abs(fps - 20.0) < 1e-9 ? joints : geometry::resample_fps(joints, fps, 20.0);
  M23_CHECK(j20.size(0) >= 2, "evaluator_features: {} frames at {} fps are fewer than 2 at 20 fps",
            joints.size(0), fps);
  return geometry::joints_to_features(j20);
}

Tensor evaluator_features(const geometry::Positions& joints, double fps) {
  return evaluator_features(geometry::to_tensor(joints), fps);
}

Tensor crop_features(const Tensor& features, int64_t max_frames, int64_t unit, bool shorter, double u) {
  const int64_t L = features.size(0);
  int64_t len = std::min(L, max_frames) / unit * unit;
  if (shorter && len > unit) len -= unit;
  M23_CHECK(len >= unit, "crop_features: {} rows are fewer than one unit of {}", L, unit);
  const int64_t start = std::min(L - len, static_cast<int64_t>(u * static_cast<double>(L - len + 1)));
  return features.slice(0, start, start + len);
}

// ---- Evaluator ----

struct Evaluator::State {
  nn::Module root{"T2MEvaluatorState"};
};

Evaluator::Evaluator(const EvaluatorConfig& cfg, text::Vocabulary vocab, data::MeanStd stats)
    : cfg_(cfg), vocab_(std::move(vocab)), stats_(std::move(stats)), state_(std::make_unique<State>()) {
  M23_CHECK(stats_.mean.numel() == geometry::hml::kDim && stats_.std.numel() == geometry::hml::kDim,
            "evaluator: Mean/Std must have {} channels", geometry::hml::kDim);
  Generator gen(cfg_.seed);
  dropout_gen_ = std::make_shared<Generator>(cfg_.seed + 1);
  net_ = std::make_shared<nn::T2MEvaluator>(cfg_.net(), gen, dropout_gen_);
  words_ = std::make_shared<nn::Embedding>(vocab_.size(), cfg_.net().text_word, gen, kWordStd);
  // The networks' children at the top level, under finest.tar's names.
  for (const auto& [name, child] : net_->children()) state_->root.register_module(name, child);
  state_->root.register_module("word_emb", words_);
  state_->root.register_module("stats", std::make_shared<StatsModule>(stats_.mean, stats_.std));
}

Evaluator::~Evaluator() = default;

nn::Module& Evaluator::module() { return state_->root; }

void Evaluator::train(bool on) { state_->root.train(on); }

void Evaluator::save(const std::filesystem::path& path, int64_t step, nn::AdamW* optim) const {
  json meta = {{"format", kFormat},
               {"evaluator", json::parse(cfg_.to_json())},
               {"vocabulary", vocab_.to_text()},
               {"mean", floats(stats_.mean)},
               {"std", floats(stats_.std)}};
  nn::CheckpointInfo info;
  info.step = step;
  info.config = meta.dump();
  nn::CheckpointExtras ex;
  ex.optim = optim;
  nn::save_checkpoint(path, state_->root, info, ex);
}

std::unique_ptr<Evaluator> Evaluator::load(const std::filesystem::path& path) {
  M23_CHECK(std::filesystem::is_regular_file(path), "evaluator {}: no such file", path.string());
  const std::string where = fmt::format("evaluator {}", path.string());
  const json j = detail::read_checkpoint_json(path, where, kFormat, "evaluator");
  EvaluatorConfig cfg;
  text::Vocabulary vocab;
  data::MeanStd stats;
  try {
    cfg = EvaluatorConfig::from_json(j.at("evaluator").dump());
    vocab = text::Vocabulary::from_text(detail::json_get<std::string>(j, "vocabulary", where),
                                        where + " vocabulary");
    const auto mean = detail::json_get<std::vector<float>>(j, "mean", where),
               sd = detail::json_get<std::vector<float>>(j, "std", where);
    M23_CHECK(mean.size() == geometry::hml::kDim && sd.size() == geometry::hml::kDim,
              "{}: mean/std must have {} values", where, geometry::hml::kDim);
    stats.mean = Tensor::from_vector({geometry::hml::kDim}, mean);
    stats.std = Tensor::from_vector({geometry::hml::kDim}, sd);
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: {}", where, e.what()));
  }
  auto ev = std::make_unique<Evaluator>(cfg, std::move(vocab), std::move(stats));
  // Strict about the networks: every parameter must have come from the file.
  const nn::PartialLoadReport r =
      nn::load_checkpoint_partial(path, ev->state_->root, {.ignore_unexpected = true});
  M23_CHECK(r.missing.empty(), "{}: parameter {} is missing", where, r.missing.empty() ? "" : r.missing[0]);
  ev->train(false);
  return ev;
}

Tensor Evaluator::embed_texts(const std::vector<std::string>& tokens, bool grad) {
  M23_CHECK(!tokens.empty(), "embed_texts: no captions");
  std::unique_ptr<NoGradGuard> guard;
  if (!grad) guard = std::make_unique<NoGradGuard>();
  const nn::T2MEvaluatorConfig nc = net_->config();
  std::vector<Tensor> parts;
  for (size_t first = 0; first < tokens.size(); first += kChunk) {
    const size_t n = std::min<size_t>(kChunk, tokens.size() - first);
    std::vector<text::T2MTokens> toks;
    int64_t L = 0;
    for (size_t i = 0; i < n; ++i) {
      toks.push_back(text::t2m_tokens(tokens[first + i]));
      L = std::max<int64_t>(L, static_cast<int64_t>(toks.back().words.size()));
    }
    std::vector<int64_t> ids(n * static_cast<size_t>(L), text::Vocabulary::kUnk), lens(n);
    std::vector<float> pos(n * static_cast<size_t>(L * nc.text_pos), 0.0f);
    for (size_t i = 0; i < n; ++i) {
      const auto& t = toks[i];
      lens[i] = t.length;
      for (size_t k = 0; k < t.words.size(); ++k) {
        const std::string& w = t.words[k];
        int64_t id = text::Vocabulary::kUnk;
        int cat = t.pos[k];
        if (w == "sos") {
          id = text::Vocabulary::kSos;
        } else if (w == "eos") {
          id = text::Vocabulary::kEos;
        } else if (w != "unk") {
          id = vocab_.id(w);
          if (id == text::Vocabulary::kUnk) cat = text::kT2MOther;  // the original's unknown word
        }
        ids[i * static_cast<size_t>(L) + k] = id;
        pos[(i * static_cast<size_t>(L) + k) * static_cast<size_t>(nc.text_pos) + static_cast<size_t>(cat)] =
            1.0f;
      }
    }
    const int64_t B = static_cast<int64_t>(n);
    Tensor w = words_->forward(ids).reshape({B, L, nc.text_word});
    Tensor p = Tensor::from_vector({B, L, nc.text_pos}, pos);
    parts.push_back(net_->encode_text(w, p, lens));
  }
  return parts.size() == 1 ? parts[0] : concat(parts, 0);
}

Tensor Evaluator::embed_features(const std::vector<Tensor>& features, bool grad) {
  M23_CHECK(!features.empty(), "embed_features: no motions");
  std::unique_ptr<NoGradGuard> guard;
  if (!grad) guard = std::make_unique<NoGradGuard>();
  const nn::T2MEvaluatorConfig nc = net_->config();
  const int64_t unit = nc.unit_length, C = nc.movement_input();
  const float* mean = stats_.mean.data();
  const float* sd = stats_.std.data();
  std::vector<Tensor> parts;
  for (size_t first = 0; first < features.size(); first += kChunk) {
    const size_t n = std::min<size_t>(kChunk, features.size() - first);
    std::vector<int64_t> lens(n);
    // Every motion padded with zeros to max_frames, as the original's loader pads to
    // max_motion_length: the convolutions' last steps see 3 rows past a motion's end, so padding to
    // the chunk's longest would make a motion's embedding depend on the others in its chunk.
    const int64_t T = cfg_.max_frames;
    for (size_t i = 0; i < n; ++i) {
      const Tensor& f = features[first + i];
      M23_CHECK(f.ndim() == 2 && f.size(1) == geometry::hml::kDim,
                "embed_features: motion {} must be (L, {}), got {}", first + i, geometry::hml::kDim,
                f.shape().str());
      lens[i] = std::min(f.size(0), cfg_.max_frames) / unit * unit;
      M23_CHECK(lens[i] >= unit, "embed_features: motion {} has {} rows, fewer than {}", first + i, f.size(0),
                unit);
    }
    const int64_t B = static_cast<int64_t>(n);
    std::vector<float> x(static_cast<size_t>(B * T * C), 0.0f);
    for (size_t i = 0; i < n; ++i) {
      const Tensor f = features[first + i].contiguous();
      const float* src = f.data();
      for (int64_t t = 0; t < lens[i]; ++t)
        for (int64_t c = 0; c < C; ++c) {
          const float v = (src[t * geometry::hml::kDim + c] - mean[c]) / sd[c];
          M23_CHECK(std::isfinite(v), "embed_features: motion {} row {} channel {} is not finite", first + i,
                    t, c);
          x[(static_cast<size_t>(i) * static_cast<size_t>(T) + static_cast<size_t>(t)) *
                static_cast<size_t>(C) +
            static_cast<size_t>(c)] = v;
        }
    }
    parts.push_back(net_->encode_motion(Tensor::from_vector({B, T, C}, x), lens));
  }
  return parts.size() == 1 ? parts[0] : concat(parts, 0);
}

// ---- training ----

EvaluatorTrainer::EvaluatorTrainer(const EvaluatorConfig& cfg, const std::vector<data::Clip3D>& clips)
    : seed_(cfg.seed) {
  M23_CHECK(cfg.batch >= 2, "evaluator: batch {} must be >= 2 (negatives come from the batch)", cfg.batch);
  M23_CHECK(cfg.min_frames >= 4 && cfg.max_frames >= cfg.min_frames,
            "evaluator: frames {}..{} must satisfy 4 <= min <= max", cfg.min_frames, cfg.max_frames);
  std::vector<std::string> captions;
  std::vector<Tensor> feats;
  for (const auto& c : clips) {
    if (c.captions.empty()) continue;
    Tensor f = evaluator_features(c.joints, c.fps);
    if (f.size(0) < cfg.min_frames) continue;
    Item it;
    it.features = f;
    for (const auto& cap : c.captions) {
      const std::string tok = cap.tokens.empty() ? text::pos_tokens(cap.text) : cap.tokens;
      it.tokens.push_back(tok);
      // The word table covers the lemmas of the token fields (what the text encoder reads).
      std::string words;
      for (const auto& w : text::t2m_tokens(tok, 1000).words)
        if (w != "sos" && w != "eos" && w != "unk") {
          if (!words.empty()) words += ' ';
          words += w;
        }
      captions.push_back(words);
    }
    feats.push_back(f);
    items_.push_back(std::move(it));
  }
  M23_CHECK(static_cast<int64_t>(items_.size()) >= cfg.batch,
            "evaluator: {} usable clips (with captions, >= {} feature rows) are fewer than a batch of {}",
            items_.size(), cfg.min_frames, cfg.batch);
  EvaluatorConfig c = cfg;
  c.clips = static_cast<int64_t>(items_.size());
  eval_ = std::make_unique<Evaluator>(c, text::Vocabulary::build(captions), data::feature_mean_std(feats));
  eval_->train(true);
  nn::AdamWOptions o;
  o.lr = cfg.lr;
  o.weight_decay = 0;  // the original uses Adam
  optim_ = std::make_unique<nn::AdamW>(eval_->module(), o);
}

EvaluatorTrainer::~EvaluatorTrainer() = default;

EvaluatorStep EvaluatorTrainer::step() {
  const EvaluatorConfig& cfg = eval_->config();
  const int64_t B = cfg.batch, unit = eval_->net().config().unit_length;
  std::mt19937_64 rng(seed_ * 0x9E3779B97F4A7C15ULL + static_cast<uint64_t>(step_) + 1);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  // B distinct clips (a clip twice would make its own motion a "negative").
  std::vector<size_t> order(items_.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  for (int64_t i = 0; i < B; ++i) {
    const size_t j =
        static_cast<size_t>(i) + static_cast<size_t>(U(rng) * static_cast<double>(order.size() - i));
    std::swap(order[static_cast<size_t>(i)], order[std::min(j, order.size() - 1)]);
  }
  std::vector<Tensor> feats;
  std::vector<std::string> toks;
  for (int64_t i = 0; i < B; ++i) {
    const Item& it = items_[order[static_cast<size_t>(i)]];
    const size_t k =
        std::min(it.tokens.size() - 1, static_cast<size_t>(U(rng) * static_cast<double>(it.tokens.size())));
    toks.push_back(it.tokens[k]);
    const bool shorter = U(rng) < 1.0 / 3.0;  // the original's coin over ['single', 'single', 'double']
    feats.push_back(crop_features(it.features, cfg.max_frames, unit, shorter, U(rng)));
  }
  const int64_t shift = 1 + static_cast<int64_t>(U(rng) * static_cast<double>(B - 1));

  eval_->train(true);
  Tensor te = eval_->embed_texts(toks, /*grad=*/true);
  Tensor me = eval_->embed_features(feats, /*grad=*/true);
  std::vector<int64_t> idx(static_cast<size_t>(B));
  for (int64_t i = 0; i < B; ++i) idx[static_cast<size_t>(i)] = (i + shift) % B;
  Tensor mis = index_select(me, 0, idx);
  const float margin = static_cast<float>(cfg.margin);
  Tensor lp = nn::contrastive_loss(te, me, Tensor::zeros({B}), margin);
  Tensor ln = nn::contrastive_loss(te, mis, Tensor::ones({B}), margin);
  Tensor loss = lp + ln;
  optim_->zero_grad();
  loss.backward();
  EvaluatorStep s;
  s.grad_norm = nn::clip_grad_norm_(eval_->module(), 1e9);  // measured, not clipped (the original)
  optim_->step();
  s.loss = loss.item();
  s.loss_pos = lp.item();
  s.loss_neg = ln.item();
  {
    const Tensor t = te.detach().contiguous(), m = me.detach().contiguous();
    const int64_t D = t.size(1);
    int64_t hits = 0;
    for (int64_t i = 0; i < B; ++i) {
      int64_t best = -1;
      double bd = 0;
      for (int64_t j = 0; j < B; ++j) {
        double d = 0;
        for (int64_t k = 0; k < D; ++k) {
          const double e = t.data()[i * D + k] - m.data()[j * D + k];
          d += e * e;
        }
        if (best < 0 || d < bd) best = j, bd = d;
      }
      hits += best == i;
    }
    s.top1 = static_cast<double>(hits) / static_cast<double>(B);
  }
  ++step_;
  return s;
}

}  // namespace m23::pipeline
