#pragma once
// The T2M evaluator as a measuring instrument (SPEC §8; Guo et al. 2022): the co-embedding networks
// of nn/t2m_evaluator.h, a word table for their text input, the feature statistics that normalise
// their motion input, and the contrastive training of text-to-motion's TextMotionMatchTrainer.
//
// Inputs, as the original evaluation loaders give them:
//   text    a caption's HumanML3D token field -> text::t2m_tokens ([sos] words [eos] [unk]..., 22
//           tokens, POS categories with the VIP lists) -> word vectors (rows of `word_emb`, a learned
//           table over the training captions' words: GloVe 300-d is the original's, and its licence
//           and 800 MB keep it out of here; unknown words get the <unk> row and category OTHER) +
//           POS one-hots;
//   motion  joints (F, 22, 3) -> resampled to 20 fps -> the 263-dim features (joints_to_features)
//           -> normalised by the evaluator's Mean/Std (HumanML3D's cal_mean_variance over the
//           training clips) -> the first 259 channels (the foot contacts dropped), at most
//           max_frames rows, the length rounded down to a multiple of unit_length (4).
// Training (EvaluatorTrainer): batches of `batch` (clip, caption) pairs, each clip randomly cropped
// as Text2MotionDatasetV2 crops (length rounded down to a multiple of 4, one unit less with
// probability 1/3 — the "double" coin — random start); loss = contrastive(text, motion, 0) +
// contrastive(text, motion shifted by s in [1, B-1], 1), margin 10, Adam(W without decay) lr 1e-4
// as the original. Differences from the original, by design: the movement encoder is trained with
// the matcher (the original pre-trains it in a motion autoencoder and freezes it), the word vectors
// are learned, the shift is never 0 (the original's np.random.randint(0, B-1) can pair a text with
// its own motion as a "negative").
//
// Checkpoint: one safetensors file (nn/checkpoint.h), the networks under their original names
// (movement_encoder.*, motion_encoder.*, text_encoder.*, as finest.tar), the word table as
// "word_emb.weight", Mean/Std as "stats.mean"/"stats.std" (frozen), and in the metadata the config
// and the vocabulary.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "data/layout.h"
#include "nn/models/t2m_evaluator.h"
#include "nn/models/text_encoder.h"
#include "nn/modules/layers.h"
#include "nn/modules/module.h"
#include "nn/modules/optim.h"
#include "tensor/rng.h"
#include "text/vocabulary.h"

namespace m23::pipeline {

struct EvaluatorConfig {
  // Network sizes: "original" (the published evaluator's), "small" (movement 256/256, motion hidden
  // 512: about 4x cheaper, for CPU training) or "tiny" (tests).
  std::string size = "small";
  int64_t batch = 32;
  int64_t min_frames = 40, max_frames = 196;  // feature rows at 20 fps (the original's limits)
  double lr = 1e-4;
  double margin = 10;
  uint64_t seed = 0;
  std::string data, split = "train";  // recorded for the record
  int64_t clips = 0;                  // training clips (set by the trainer)

  nn::T2MEvaluatorConfig net() const;
  std::string to_json() const;
  static EvaluatorConfig from_json(const std::string& text);
};

// One training or evaluation motion: its raw 263-dim features at 20 fps.
Tensor evaluator_features(const geometry::Positions& joints, double fps);
Tensor evaluator_features(const Tensor& joints, double fps);  // (F, 22, 3)

class Evaluator {
 public:
  // Fresh networks for `vocab` (the words the word table covers) and the feature statistics.
  Evaluator(const EvaluatorConfig& cfg, text::Vocabulary vocab, data::MeanStd stats);
  static std::unique_ptr<Evaluator> load(const std::filesystem::path& path);
  // The published T2M evaluator (pipeline/evaluator_t2m.cpp), from a directory of its files:
  //   finest.tar (or text_mot_match/model/finest.tar, t2m/text_mot_match/model/finest.tar)  the
  //       networks, torch.save (legacy or zip)
  //   glove/our_vab_data.npy, our_vab_words.pkl, our_vab_idx.pkl  the GloVe word table
  //   meta/mean.npy, meta/std.npy (or mean.npy, t2m_mean.npy, dataset/t2m_mean.npy and the same
  //       for std)  the evaluator's feature statistics
  // so DIR may be a checkout of MDM's code after its download scripts (t2m/, glove/, dataset/).
  // The sizes come from the weights (the "original", "small" or "tiny" preset they match); words
  // without a vector read as unk with category OTHER, as the original's WordVectorizer.
  static std::unique_ptr<Evaluator> load_t2m(const std::filesystem::path& dir);
  // "t2m:DIR" -> load_t2m(DIR), anything else -> load(path).
  static std::unique_ptr<Evaluator> open(const std::string& spec);
  ~Evaluator();

  // Captions' token fields (text::pos_tokens output; an empty field is the empty caption) ->
  // (N, coemb). Batched internally; no gradient unless `grad`.
  Tensor embed_texts(const std::vector<std::string>& tokens, bool grad = false);
  // Raw features (L_i, 263) (evaluator_features), each at least unit_length rows; rows beyond
  // max_frames are ignored and lengths are rounded down to multiples of unit_length -> (N, coemb).
  Tensor embed_features(const std::vector<Tensor>& features, bool grad = false);

  const EvaluatorConfig& config() const { return cfg_; }
  const text::Vocabulary& vocabulary() const { return vocab_; }
  const data::MeanStd& stats() const { return stats_; }
  nn::Module& module();  // net children + word_emb (+ the frozen stats)
  nn::T2MEvaluator& net() { return *net_; }
  void train(bool on);
  // Writes the checkpoint (atomically); with `optim` its state too.
  void save(const std::filesystem::path& path, int64_t step, nn::AdamW* optim = nullptr) const;

 private:
  struct State;
  EvaluatorConfig cfg_;
  text::Vocabulary vocab_;
  data::MeanStd stats_;
  std::shared_ptr<Generator> dropout_gen_;
  std::shared_ptr<nn::T2MEvaluator> net_;
  std::shared_ptr<nn::Embedding> words_;
  std::unique_ptr<State> state_;
};

struct EvaluatorStep {
  double loss = 0, loss_pos = 0, loss_neg = 0, grad_norm = 0;
  // The batch's matching accuracy: how often a caption's own motion is its nearest.
  double top1 = 0;
};

class EvaluatorTrainer {
 public:
  // clips: the training clips (20 fps joints with captions; clips shorter than min_frames + 1
  // frames or without captions are left out).
  EvaluatorTrainer(const EvaluatorConfig& cfg, const std::vector<data::Clip3D>& clips);
  ~EvaluatorTrainer();
  EvaluatorStep step();
  int64_t steps_done() const { return step_; }
  int64_t clips_used() const { return static_cast<int64_t>(items_.size()); }
  Evaluator& evaluator() { return *eval_; }
  void save(const std::filesystem::path& path) const { eval_->save(path, step_, optim_.get()); }

 private:
  struct Item {
    Tensor features;  // (L, 263) raw
    std::vector<std::string> tokens;
  };
  std::vector<Item> items_;
  std::unique_ptr<Evaluator> eval_;
  std::unique_ptr<nn::AdamW> optim_;
  int64_t step_ = 0;
  uint64_t seed_ = 0;
};

// The Text2MotionDatasetV2 crop of a (L, 263) feature sequence for a given coin and start fraction:
// length = (min(L, max) / unit) * unit, one unit less when `shorter`; start = u * (L - length + 1).
Tensor crop_features(const Tensor& features, int64_t max_frames, int64_t unit, bool shorter, double u);

}  // namespace m23::pipeline
