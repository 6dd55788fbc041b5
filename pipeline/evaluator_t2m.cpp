// Evaluator::load_t2m: the published T2M evaluator's files (pipeline/evaluator.h), read without
// Python: finest.tar through tensor/io_torch.h, the GloVe pickles through the restricted unpickler.
#include <fmt/format.h>

#include <cstring>

#include "pipeline/evaluator.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/io_npy.h"
#include "tensor/io_pickle.h"
#include "tensor/io_torch.h"

namespace m23::pipeline {

namespace fs = std::filesystem;

namespace {

fs::path first_existing(const fs::path& dir, std::initializer_list<const char*> names, const char* what) {
  for (const char* n : names)
    if (fs::is_regular_file(dir / n)) return dir / n;
  std::string tried;
  for (const char* n : names) tried += fmt::format("{}{}", tried.empty() ? "" : ", ", n);
  throw Error(fmt::format("T2M evaluator {}: no {} ({} are looked for)", dir.string(), what, tried));
}

pickle::Unpickled read_pickle(const fs::path& path, std::vector<uint8_t>& bytes) {
  const std::string s = read_text_file_bounded(path, "T2M evaluator", uint64_t{256} << 20);
  bytes.assign(s.begin(), s.end());
  return pickle::unpickle(bytes, path.string());
}

int64_t dim_of(const TorchFile& f, const std::string& name, int d, const fs::path& path) {
  const HostArray* a = f.find(name);
  M23_CHECK(a, "T2M evaluator {}: no tensor '{}'", path.string(), name);
  M23_CHECK(d < a->shape.ndim(), "T2M evaluator {}: '{}' has shape {}", path.string(), name, a->shape.str());
  return a->shape[d];
}

}  // namespace

std::unique_ptr<Evaluator> Evaluator::open(const std::string& spec) {
  if (spec.starts_with("t2m:")) return load_t2m(spec.substr(4));
  return load(spec);
}

std::unique_ptr<Evaluator> Evaluator::load_t2m(const fs::path& dir) {
  M23_CHECK(fs::is_directory(dir), "T2M evaluator {}: not a directory", dir.string());
  const fs::path finest = first_existing(
      dir, {"finest.tar", "text_mot_match/model/finest.tar", "t2m/text_mot_match/model/finest.tar"},
      "finest.tar");
  // The networks: finest.tar's three state dicts (its optimiser states are read and left).
  TorchReadOptions topt;
  topt.skip = {"numpy.core.multiarray.scalar", "numpy.dtype"};
  const TorchFile f = read_torch(finest, topt);
  nn::T2MEvaluatorConfig got = nn::T2MEvaluatorConfig::original();
  got.movement_hidden = dim_of(f, "movement_encoder.main.0.weight", 0, finest);
  got.movement_latent = dim_of(f, "movement_encoder.main.3.weight", 0, finest);
  got.motion_hidden = dim_of(f, "motion_encoder.input_emb.weight", 0, finest);
  got.coemb = dim_of(f, "motion_encoder.output_net.3.weight", 0, finest);
  got.text_word = dim_of(f, "text_encoder.pos_emb.weight", 0, finest);
  got.text_pos = dim_of(f, "text_encoder.pos_emb.weight", 1, finest);
  got.text_hidden = dim_of(f, "text_encoder.input_emb.weight", 0, finest);
  got.dim_pose = dim_of(f, "movement_encoder.main.0.weight", 1, finest) + 4;
  EvaluatorConfig cfg;
  bool matched = false;
  for (const char* size : {"original", "small", "tiny"}) {
    cfg.size = size;
    const nn::T2MEvaluatorConfig c = cfg.net();
    if (c.movement_hidden == got.movement_hidden && c.movement_latent == got.movement_latent &&
        c.motion_hidden == got.motion_hidden && c.coemb == got.coemb && c.text_word == got.text_word &&
        c.text_pos == got.text_pos && c.text_hidden == got.text_hidden && c.dim_pose == got.dim_pose) {
      matched = true;
      break;
    }
  }
  M23_CHECK(
      matched,
      "T2M evaluator {}: sizes (movement {}/{}, motion {}, word {}, pos {}, text {}, co-embedding {}, pose "
      "{}) are not the published evaluator's (nor m23's small or tiny)",
      finest.string(), got.movement_hidden, got.movement_latent, got.motion_hidden, got.text_word,
      got.text_pos, got.text_hidden, got.coemb, got.dim_pose);
  cfg.data = dir.string();

  // The word table: rows data[idx[w]] for the words of words.pkl.
  const fs::path glove = dir / "glove";
  const HostArray data = read_npy(first_existing(glove, {"our_vab_data.npy"}, "glove/our_vab_data.npy"));
  M23_CHECK(data.shape.ndim() == 2 && data.shape[1] == got.text_word,
            "T2M evaluator {}: our_vab_data.npy is {}, the text encoder reads {}-d words", dir.string(),
            data.shape.str(), got.text_word);
  const std::vector<float> vec = data.to_float();
  std::vector<uint8_t> wbytes, ibytes;
  const fs::path words_path = first_existing(glove, {"our_vab_words.pkl"}, "glove/our_vab_words.pkl");
  const fs::path idx_path = first_existing(glove, {"our_vab_idx.pkl"}, "glove/our_vab_idx.pkl");
  const pickle::Unpickled words = read_pickle(words_path, wbytes);
  const pickle::Unpickled idx = read_pickle(idx_path, ibytes);
  M23_CHECK(words.root->kind == pickle::Kind::List, "T2M evaluator {}: a {}, not a list of words",
            words_path.string(), pickle::kind_name(words.root->kind));
  M23_CHECK(idx.root->kind == pickle::Kind::Dict, "T2M evaluator {}: a {}, not a dict of word -> row",
            idx_path.string(), pickle::kind_name(idx.root->kind));
  const int64_t rows = data.shape[0];
  const auto row_of = [&](const std::string& w) -> int64_t {
    const pickle::Value* r = idx.root->get(w);
    M23_CHECK(r && r->kind == pickle::Kind::Int && r->i >= 0 && r->i < rows,
              "T2M evaluator {}: word '{}' has no row in 0..{}", idx_path.string(), w, rows - 1);
    return r->i;
  };
  std::string vtext = text::Vocabulary().to_text();  // header and the four special tokens
  std::vector<std::pair<std::string, int64_t>> table;
  for (const pickle::Value* w : words.root->items) {
    M23_CHECK(w->kind == pickle::Kind::Str && !w->s.empty() &&
                  w->s.find_first_of(" \t\n\r\v\f") == std::string::npos,
              "T2M evaluator {}: a word that is not a non-empty string without spaces", words_path.string());
    if (w->s == "sos" || w->s == "eos" || w->s == "unk") continue;
    if (w->s.front() == '<') continue;  // cannot be one of m23's special tokens
    table.emplace_back(w->s, row_of(w->s));
    vtext += w->s + "\n";
  }
  text::Vocabulary vocab = text::Vocabulary::from_text(vtext, words_path.string());

  // The statistics.
  data::MeanStd stats;
  stats.mean =
      read_npy(first_existing(dir, {"meta/mean.npy", "mean.npy", "t2m_mean.npy", "dataset/t2m_mean.npy"},
                              "mean.npy"))
          .to_tensor()
          .reshape({-1});
  stats.std = read_npy(first_existing(dir, {"meta/std.npy", "std.npy", "t2m_std.npy", "dataset/t2m_std.npy"},
                                      "std.npy"))
                  .to_tensor()
                  .reshape({-1});
  M23_CHECK(stats.mean.numel() == got.dim_pose && stats.std.numel() == got.dim_pose,
            "T2M evaluator {}: mean/std have {}/{} values, the evaluator {}", dir.string(),
            stats.mean.numel(), stats.std.numel(), got.dim_pose);
  for (float s : stats.std.to_vector())
    M23_CHECK(std::isfinite(s) && s > 0, "T2M evaluator {}: std.npy holds {} (must be > 0)", dir.string(), s);

  auto ev = std::make_unique<Evaluator>(cfg, std::move(vocab), std::move(stats));
  {
    NoGradGuard ng;
    // The networks: every parameter from finest.tar, shapes checked.
    for (auto& [name, p] : ev->net_->named_parameters()) {
      const HostArray* a = f.find(name);
      M23_CHECK(a, "T2M evaluator {}: no tensor '{}'", finest.string(), name);
      M23_CHECK(a->shape == p.shape(), "T2M evaluator {}: '{}' is {}, the network's is {}", finest.string(),
                name, a->shape.str(), p.shape().str());
      p.copy_(a->to_tensor());
    }
    // The words: <pad> 0, <unk>/<sos>/<eos> the table's unk/sos/eos, then each word's row.
    Tensor w = Tensor::zeros(ev->words_->weight().shape());
    const int64_t D = got.text_word;
    const auto put = [&](int64_t id, int64_t row) {
      std::memcpy(w.data() + id * D, vec.data() + row * D, static_cast<size_t>(D) * sizeof(float));
    };
    put(text::Vocabulary::kUnk, row_of("unk"));
    put(text::Vocabulary::kSos, row_of("sos"));
    put(text::Vocabulary::kEos, row_of("eos"));
    for (const auto& [word, row] : table) put(ev->vocab_.id(word), row);
    Tensor weight = ev->words_->weight();
    weight.copy_(w);
  }
  ev->train(false);
  return ev;
}

}  // namespace m23::pipeline
