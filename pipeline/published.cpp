#include "pipeline/published.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "nn/models/clip_text_encoder.h"
#include "nn/modules/layers.h"
#include "pipeline/checkpoint_meta.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/io_safetensors.h"
#include "tensor/io_torch.h"

namespace m23::pipeline {
namespace {

using detail::json;

constexpr const char* kInputKey = "input_process.poseEmbedding.weight";

const HostArray& need(const StateLookup& find, const std::string& source, const std::string& key) {
  const HostArray* a = find(key);
  M23_CHECK(a != nullptr, "{}: missing key '{}'", source, key);
  return *a;
}

int64_t dim_of(const HostArray& a, int d, const std::string& source, const std::string& key, int ndim) {
  M23_CHECK(a.shape.ndim() == ndim, "{}: '{}' must be {}-D, got {}", source, key, ndim, a.shape.str());
  return a.shape[d];
}

bool is_pe_key(const std::string& key) {
  return std::any_of(std::begin(kPublishedPeKeys), std::end(kPublishedPeKeys),
                     [&](const char* k) { return key == k; });
}

// The first 8 bytes of a file (fewer if it is shorter).
std::string head_bytes(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  M23_CHECK(f.good(), "{}: cannot open", path.string());
  std::string b(8, '\0');
  f.read(b.data(), 8);
  b.resize(static_cast<size_t>(f.gcount()));
  return b;
}

bool is_torch_bytes(const std::string& b) {
  // zip (torch >= 1.6, TorchScript) or a pickle of protocol 2+ (the legacy format's magic number)
  return b.rfind("PK\x03\x04", 0) == 0 ||
         (b.size() >= 2 && static_cast<unsigned char>(b[0]) == 0x80 &&
          static_cast<unsigned char>(b[1]) >= 2 && static_cast<unsigned char>(b[1]) <= 5);
}

// The prefix under which a denoiser's input projection sits, among `names`: the multi-view one if
// there are several; the others are listed in `others`.
std::string denoiser_prefix(const std::vector<std::string>& names, const std::string& source,
                            std::vector<std::string>* others) {
  std::vector<std::string> found;
  const std::string suffix = kInputKey;
  for (const std::string& n : names)
    if (n.size() >= suffix.size() && n.compare(n.size() - suffix.size(), suffix.size(), suffix) == 0 &&
        (n.size() == suffix.size() || n[n.size() - suffix.size() - 1] == '.'))
      found.push_back(n.substr(0, n.size() - suffix.size()));
  M23_CHECK(!found.empty(), "{}: no denoiser in this file (no key ending in '{}')", source, suffix);
  std::string pick;
  if (found.size() == 1) {
    pick = found[0];
  } else {
    std::vector<std::string> mv;
    for (const std::string& p : found)
      if (p.find("denoisermv") != std::string::npos) mv.push_back(p);
    M23_CHECK(mv.size() == 1, "{}: {} denoisers ('{}'): which one is the multi-view model is not clear",
              source, found.size(), fmt::join(found, "', '"));
    pick = mv[0];
  }
  for (const std::string& p : found)
    if (p != pick) others->push_back(p);
  return pick;
}

// The value of `key` in the first JSON object (depth first) that has it, or null.
const json* find_key(const json& j, const std::string& key) {
  if (j.is_object()) {
    if (auto it = j.find(key); it != j.end()) return &*it;
    for (const auto& [k, v] : j.items())
      if (const json* r = find_key(v, key)) return r;
  } else if (j.is_array()) {
    for (const json& v : j)
      if (const json* r = find_key(v, key)) return r;
  }
  return nullptr;
}

}  // namespace

nn::DenoiserConfig infer_denoiser_config(const StateLookup& find, const std::string& source, int64_t heads) {
  nn::DenoiserConfig c;
  c.heads = heads;
  c.dropout = 0;
  const HostArray& in = need(find, source, kInputKey);
  c.dim = dim_of(in, 0, source, kInputKey, 2);
  c.channels = in.shape[1];
  c.text_dim = dim_of(need(find, source, "embed_text.weight"), 1, source, "embed_text.weight", 2);
  c.ff = dim_of(need(find, source, "seqTransDecoder.layers.0.linear1.weight"), 0, source,
                "seqTransDecoder.layers.0.linear1.weight", 2);
  c.layers = 0;
  while (find(fmt::format("seqTransDecoder.layers.{}.linear1.weight", c.layers))) ++c.layers;
  c.multiview = find("seqTransDecoder.layers.0.mv_attn.in_proj_weight") != nullptr;
  if (c.multiview)
    c.cam_dim = dim_of(need(find, source, "embed_cam.weight"), 1, source, "embed_cam.weight", 2);
  if (const HostArray* pe = find(kPublishedPeKeys[0])) c.max_len = pe->shape.ndim() >= 1 ? pe->shape[0] : 0;
  M23_CHECK(c.heads >= 1 && c.dim % c.heads == 0, "{}: width {} is not divisible by {} heads", source, c.dim,
            c.heads);
  return c;
}

void load_denoiser_state(nn::Denoiser& model, const std::vector<std::pair<std::string, HostArray>>& state,
                         const std::string& source, const std::vector<std::string>& ignore) {
  std::map<std::string, Tensor> params;
  for (const auto& [name, p] : model.named_parameters()) params.emplace(name, p);
  const std::set<std::string> skip(ignore.begin(), ignore.end());
  std::map<std::string, const HostArray*> given;
  Tensor pe_loaded;
  std::string pe_key;
  for (const auto& [key, arr] : state) {
    if (skip.count(key)) continue;
    if (is_pe_key(key)) {
      // The model's state: torch's float32 table. The published code stores the one table twice (the
      // timestep embedder shares it): the two must agree exactly.
      const Tensor table = arr.to_tensor();
      if (pe_loaded.defined()) {
        M23_CHECK(table.numel() == pe_loaded.numel() && table.to_vector() == pe_loaded.to_vector(),
                  "{}: buffer '{}' is not the same table as '{}'", source, key, pe_key);
        continue;
      }
      auto& pe = static_cast<nn::PositionalEncoding&>(model.submodule("sequence_pos_encoder"));
      try {
        pe.set_pe(table);
      } catch (const Error& e) {
        throw Error(fmt::format("{}: buffer '{}': {}", source, key, e.what()));
      }
      pe_loaded = table;
      pe_key = key;
      continue;
    }
    auto it = params.find(key);
    M23_CHECK(it != params.end(), "{}: unexpected key '{}' (not a parameter of the denoiser {})", source, key,
              model.config().str());
    M23_CHECK(arr.shape == it->second.shape(), "{}: '{}' has shape {}, the model's is {}", source, key,
              arr.shape.str(), it->second.shape().str());
    M23_CHECK(given.emplace(key, &arr).second, "{}: key '{}' appears twice", source, key);
  }
  for (const auto& [name, p] : params)
    M23_CHECK(given.count(name), "{}: missing key '{}' (a parameter of the denoiser {})", source, name,
              model.config().str());
  NoGradGuard g;
  for (auto& [name, p] : params) {
    const Tensor v = given.at(name)->to_tensor();
    for (float e : v.to_vector())
      M23_CHECK(std::isfinite(e), "{}: '{}' holds a non-finite value", source, name);
    p.copy_(v);
  }
}

bool is_published_checkpoint(const std::filesystem::path& path) {
  if (is_torch_bytes(head_bytes(path))) return true;
  // safetensors: m23's checkpoints carry their trainer metadata; a converted state dict does not.
  // Only the header is read (the normal reader reports a malformed file).
  std::ifstream f(path, std::ios::binary);
  uint64_t n = 0;
  std::error_code ec;
  const uintmax_t size = std::filesystem::file_size(path, ec);
  if (!f.read(reinterpret_cast<char*>(&n), sizeof n) || ec || n > size - sizeof n ||
      n > (uint64_t{100} << 20))
    return false;
  std::string header(n, '\0');
  if (!f.read(header.data(), static_cast<std::streamsize>(n))) return false;
  const json h = json::parse(header, nullptr, /*allow_exceptions=*/false);
  if (!h.is_object()) return false;
  if (auto m = h.find("__metadata__"); m != h.end() && m->is_object())
    if (auto c = m->find("config");
        c != m->end() && c->is_string() && c->get<std::string>().find("\"format\"") != std::string::npos)
      return false;
  const std::string suffix = kInputKey;
  for (const auto& [name, v] : h.items())
    if (name.size() >= suffix.size() &&
        name.compare(name.size() - suffix.size(), std::string::npos, suffix) == 0)
      return true;
  return false;
}

PublishedState read_published_state(const std::filesystem::path& path) {
  const std::string source = path.string();
  PublishedState out;
  std::vector<std::pair<std::string, HostArray>> all;
  if (is_torch_bytes(head_bytes(path))) {
    // The object tree first (no storage read), to find the state dict and the settings; Lightning's
    // and hydra's config classes in the hyper-parameters are read as opaque values, never called.
    TorchReadOptions o;
    o.skip = {"omegaconf.*",        "hydra.*",  "pytorch_lightning.*", "lightning.*", "lightning_fabric.*",
              "argparse.Namespace", "pathlib.*"};
    o.tensors = false;
    const TorchFile tree = read_torch(path, o);
    const pickle::Value* root = tree.tree.root;
    const pickle::Value* sd = torch_select(root, "state_dict");
    if (sd) {
      o.select = "state_dict";
      out.prefix = "state_dict.";
      if (const pickle::Value* hp = torch_select(root, "hyper_parameters")) {
        std::vector<std::string> dropped;
        out.hyper_parameters = torch_plain_json(hp, &dropped);
      }
      if (const pickle::Value* gs = torch_select(root, "global_step"); gs && gs->kind == pickle::Kind::Int)
        out.step = gs->i;
    }
    o.tensors = true;
    TorchFile f = read_torch(path, o);
    out.format =
        fmt::format("{} ({})", sd ? "Lightning checkpoint" : "state dict", torch_format_name(f.format));
    all = std::move(f.tensors);
  } else {
    SafeTensorsFile f = read_safetensors(path);
    out.format = "state dict (safetensors)";
    if (auto it = f.metadata.find("hyper_parameters"); it != f.metadata.end())
      out.hyper_parameters = it->second;
    if (auto it = f.metadata.find("global_step"); it != f.metadata.end()) {
      try {
        out.step = std::stoll(it->second);
      } catch (const std::exception&) {
      }
    }
    all = std::move(f.tensors);
  }
  std::vector<std::string> names;
  for (const auto& [n, a] : all) names.push_back(n);
  const std::string prefix = denoiser_prefix(names, source, &out.other_prefixes);
  out.prefix += prefix;
  for (auto& [n, a] : all)
    if (n.compare(0, prefix.size(), prefix) == 0)
      out.tensors.emplace_back(n.substr(prefix.size()), std::move(a));
  return out;
}

TrainedModel load_published(const std::filesystem::path& path, const LoadOverrides& overrides) {
  const std::string source = path.string();
  const PublishedState st = read_published_state(path);
  std::map<std::string, const HostArray*> by_name;
  for (const auto& [n, a] : st.tensors) by_name.emplace(n, &a);
  const StateLookup find = [&](const std::string& k) -> const HostArray* {
    auto it = by_name.find(k);
    return it == by_name.end() ? nullptr : it->second;
  };
  for (const char* k : {"seqTransEncoder.layers.0.linear1.weight"})
    M23_CHECK(!find(k),
              "{}: an encoder-only denoiser (with_projection: pooled text added to the time token); "
              "m23's is the released decoder with cross-attention to CLIP's tokens (SPEC §3)",
              source);
  // Heads: the flag, else the hyper-parameters, else SPEC's.
  int64_t heads = overrides.heads;
  std::string heads_from = "--heads";
  json hp;
  if (!st.hyper_parameters.empty()) {
    try {
      hp = json::parse(st.hyper_parameters);
    } catch (const json::exception&) {
      hp = json();
    }
  }
  if (heads == 0) {
    if (const json* h = find_key(hp, "num_heads"); h && h->is_number_integer()) {
      heads = h->get<int64_t>();
      heads_from = "hyper_parameters";
    } else {
      heads = nn::DenoiserConfig{}.heads;
      heads_from = "SPEC's default (the checkpoint does not say)";
    }
  }
  nn::DenoiserConfig mc = infer_denoiser_config(find, source, heads);
  // The sizes the hyper-parameters state must be the weights' (else the file is not what it says).
  for (const auto& [key, have] : {std::pair<const char*, int64_t>{"latent_dim", mc.dim},
                                  {"ff_size", mc.ff},
                                  {"num_layers", mc.layers},
                                  {"text_dim", mc.text_dim}})
    if (const json* d = find_key(hp, key); d && d->is_number_integer())
      M23_CHECK(d->get<int64_t>() == have, "{}: hyper_parameters say {} {}, the weights {}", source, key,
                d->get<int64_t>(), have);
  // The released model's 2D condition (is_2dinput) is not used when sampling from text: its weights
  // are read past. Anything else unknown is an error (load_denoiser_state).
  std::vector<std::string> ignore;
  for (const auto& [n, a] : st.tensors)
    if (n.rfind("embed_cond2d.", 0) == 0) ignore.push_back(n);

  M23_CHECK(!overrides.text_encoder.empty(),
            "{}: a published checkpoint holds no CLIP weights (they are stripped on save): give "
            "--text-encoder clip:ViT-B-32.pt (OpenAI's file, or Hugging Face's model.safetensors) and "
            "--clip-vocab bpe_simple_vocab_16e6.txt.gz",
            source);
  nn::ClipTextEncoder::Output kind;
  M23_CHECK(nn::parse_clip_spec(overrides.text_encoder, nullptr, &kind) &&
                kind == nn::ClipTextEncoder::Output::Tokens,
            "{}: the released model reads CLIP's token features: --text-encoder clip:WEIGHTS, not {}", source,
            overrides.text_encoder);
  TrainerConfig cfg;
  cfg.stage = mc.multiview ? Stage::MultiView : Stage::TwoD;
  cfg.views = 4;
  cfg.text_encoder = overrides.text_encoder;
  cfg.clip_vocab = overrides.clip_vocab;
  cfg.licences = {
      fmt::format("published weights ({}): the licence their publisher gives them and their "
                  "training data's",
                  path.filename().string())};

  TrainedModel out;
  out.stats = overrides.stats.empty() ? published_channel_stats() : ChannelStats::load(overrides.stats);
  M23_CHECK(out.stats.channels() == mc.channels, "{}: {} channel statistics for a denoiser of {} channels",
            overrides.stats.empty() ? "the published statistics" : overrides.stats, out.stats.channels(),
            mc.channels);
  out.config = cfg;
  out.step = st.step;
  Generator g(0);
  out.model = std::make_shared<nn::Denoiser>(mc, g);
  load_denoiser_state(*out.model, st.tensors, source, ignore);
  out.text = make_text_encoder(cfg, text::Vocabulary(), mc, 0, g);
  out.model->eval();
  out.text->eval();
  out.model->set_trainable(false);
  out.text->set_trainable(false);
  std::fprintf(
      stderr, "%s: %s, denoiser under '%s' (%s, heads from %s)%s\n", source.c_str(), st.format.c_str(),
      st.prefix.c_str(), mc.str().c_str(), heads_from.c_str(),
      st.other_prefixes.empty()
          ? ""
          : fmt::format("; also holds '{}', not read", fmt::join(st.other_prefixes, "', '")).c_str());
  return out;
}

}  // namespace m23::pipeline
