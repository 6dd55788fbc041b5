#include "nn/models/clip_text.h"

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/io_safetensors.h"
#include "tensor/io_torch.h"
#include "tensor/ops.h"

namespace m23::nn {

namespace {

std::shared_ptr<Module> container(Module& parent, const std::string& name) {
  return parent.register_module(name, std::make_shared<Module>("ClipText"));
}

void linear_params(Module& m, int64_t in, int64_t out) {
  m.register_parameter("weight", Tensor::zeros({out, in}));
  m.register_parameter("bias", Tensor::zeros({out}));
}

void norm_params(Module& m, int64_t dim) {
  m.register_parameter("weight", Tensor::zeros({dim}));
  m.register_parameter("bias", Tensor::zeros({dim}));
}

// The prefix P for which P + suffix is a key (the first such key in name order), or nullopt.
std::optional<std::string> prefix_of(const std::map<std::string, Tensor>& sd, const std::string& suffix,
                                     const std::string& not_containing = "") {
  for (const auto& [k, v] : sd)
    if (k.size() >= suffix.size() && k.ends_with(suffix)) {
      const std::string p = k.substr(0, k.size() - suffix.size());
      if (!p.empty() && p.back() != '.') continue;
      if (!not_containing.empty() && k.find(not_containing) != std::string::npos) continue;
      return p;
    }
  return std::nullopt;
}

const Tensor& need(const std::map<std::string, Tensor>& sd, const std::string& key,
                   const std::string& source) {
  const auto it = sd.find(key);
  M23_CHECK(it != sd.end(), "CLIP text model: {}: no weight '{}'", source, key);
  return it->second;
}

int64_t count_layers(const std::map<std::string, Tensor>& sd, const std::string& stem,
                     const std::string& leaf) {
  int64_t n = 0;
  while (sd.count(fmt::format("{}{}.{}", stem, n, leaf))) ++n;
  return n;
}

}  // namespace

ClipTextModel::ClipTextModel(const ClipTextConfig& cfg) : Module("ClipTextModel"), cfg_(cfg) {
  M23_CHECK(
      cfg.vocab >= 2 && cfg.context >= 1 && cfg.width >= 1 && cfg.heads >= 1 && cfg.layers >= 0 &&
          cfg.embed_dim >= 0,
      "ClipTextModel: invalid sizes (vocab {}, context {}, width {}, heads {}, layers {}, projection {})",
      cfg.vocab, cfg.context, cfg.width, cfg.heads, cfg.layers, cfg.embed_dim);
  M23_CHECK(cfg.width % cfg.heads == 0, "ClipTextModel: width {} is not a multiple of {} heads", cfg.width,
            cfg.heads);
  const int64_t w = cfg.width;
  container(*this, "token_embedding")->register_parameter("weight", Tensor::zeros({cfg.vocab, w}));
  register_parameter("positional_embedding", Tensor::zeros({cfg.context, w}));
  auto blocks = container(*container(*this, "transformer"), "resblocks");
  for (int64_t i = 0; i < cfg.layers; ++i) {
    auto b = container(*blocks, std::to_string(i));
    norm_params(*container(*b, "ln_1"), w);
    auto attn = container(*b, "attn");
    attn->register_parameter("in_proj_weight", Tensor::zeros({3 * w, w}));
    attn->register_parameter("in_proj_bias", Tensor::zeros({3 * w}));
    linear_params(*container(*attn, "out_proj"), w, w);
    norm_params(*container(*b, "ln_2"), w);
    auto mlp = container(*b, "mlp");
    linear_params(*container(*mlp, "c_fc"), w, 4 * w);
    linear_params(*container(*mlp, "c_proj"), 4 * w, w);
  }
  norm_params(*container(*this, "ln_final"), w);
  if (cfg.embed_dim > 0) register_parameter("text_projection", Tensor::zeros({w, cfg.embed_dim}));
  set_trainable(false);
}

std::shared_ptr<ClipTextModel> ClipTextModel::from_state_dict(const std::map<std::string, Tensor>& sd,
                                                              const std::string& source, int64_t heads,
                                                              std::string* layout) {
  // OpenAI's names, or Hugging Face's, as OpenAI-named tensors.
  std::map<std::string, Tensor> w;
  const auto hf = prefix_of(sd, "embeddings.token_embedding.weight");
  const auto oa = prefix_of(sd, "token_embedding.weight", "embeddings.token_embedding");
  M23_CHECK(
      hf || oa,
      "CLIP text model: {}: neither OpenAI's names (token_embedding.weight, transformer.resblocks.N...) nor "
      "Hugging Face's (text_model.embeddings.token_embedding.weight, ...) are there",
      source);
  if (oa) {
    const std::string& p = *oa;
    for (const auto& [k, v] : sd)
      if (k.starts_with(p)) w[k.substr(p.size())] = v;
    if (layout) *layout = "openai";
  } else {
    const std::string& p = *hf;  // "text_model." (or "")
    const std::string outer = p.ends_with("text_model.") ? p.substr(0, p.size() - 11) : p;
    w["token_embedding.weight"] = need(sd, p + "embeddings.token_embedding.weight", source);
    w["positional_embedding"] = need(sd, p + "embeddings.position_embedding.weight", source);
    const std::string stem = p + "encoder.layers.";
    const int64_t n = count_layers(sd, stem, "layer_norm1.weight");
    for (int64_t i = 0; i < n; ++i) {
      const std::string h = fmt::format("{}{}.", stem, i), o = fmt::format("transformer.resblocks.{}.", i);
      std::vector<Tensor> ws, bs;
      for (const char* q : {"q_proj", "k_proj", "v_proj"}) {
        ws.push_back(need(sd, h + "self_attn." + q + ".weight", source));
        bs.push_back(need(sd, h + "self_attn." + q + ".bias", source));
      }
      NoGradGuard ng;
      w[o + "attn.in_proj_weight"] = concat(ws, 0);
      w[o + "attn.in_proj_bias"] = concat(bs, 0);
      for (const char* x : {"weight", "bias"}) {
        w[o + "attn.out_proj." + x] = need(sd, h + "self_attn.out_proj." + x, source);
        w[o + "ln_1." + x] = need(sd, h + "layer_norm1." + x, source);
        w[o + "ln_2." + x] = need(sd, h + "layer_norm2." + x, source);
        w[o + "mlp.c_fc." + x] = need(sd, h + "mlp.fc1." + x, source);
        w[o + "mlp.c_proj." + x] = need(sd, h + "mlp.fc2." + x, source);
      }
    }
    w["ln_final.weight"] = need(sd, p + "final_layer_norm.weight", source);
    w["ln_final.bias"] = need(sd, p + "final_layer_norm.bias", source);
    if (const auto it = sd.find(outer + "text_projection.weight"); it != sd.end())
      w["text_projection"] = it->second.transpose(0, 1).contiguous();
    if (layout) *layout = "huggingface";
  }
  const Tensor& emb = need(w, "token_embedding.weight", source);
  const Tensor& pos = need(w, "positional_embedding", source);
  M23_CHECK(emb.ndim() == 2 && pos.ndim() == 2 && pos.size(1) == emb.size(1),
            "CLIP text model: {}: token_embedding {} and positional_embedding {} do not fit", source,
            emb.shape(), pos.shape());
  ClipTextConfig cfg;
  cfg.vocab = emb.size(0);
  cfg.width = emb.size(1);
  cfg.context = pos.size(0);
  cfg.heads = heads > 0 ? heads : cfg.width / 64;
  M23_CHECK(cfg.heads >= 1, "CLIP text model: {}: width {} is below 64: give the number of heads", source,
            cfg.width);
  cfg.layers = count_layers(w, "transformer.resblocks.", "ln_1.weight");
  const auto proj = w.find("text_projection");
  cfg.embed_dim = proj == w.end() ? 0 : proj->second.size(1);
  auto model = std::make_shared<ClipTextModel>(cfg);
  for (auto& [name, param] : model->named_parameters()) {
    const Tensor& src = need(w, name, source);
    M23_CHECK(src.shape() == param.shape(), "CLIP text model: {}: '{}' is {}, the model needs {}", source,
              name, src.shape(), param.shape());
    const Tensor c = src.contiguous();
    std::memcpy(param.data(), c.data(), static_cast<size_t>(param.numel()) * sizeof(float));
  }
  return model;
}

std::shared_ptr<ClipTextModel> ClipTextModel::load(const std::filesystem::path& path, int64_t heads,
                                                   std::string* layout) {
  std::map<std::string, Tensor> sd;
  if (path.extension() == ".safetensors") {
    sd = load_safetensors(path);
  } else {
    TorchReadOptions opt;
    const TorchFile f = read_torch(path, opt);
    for (const auto& [name, a] : f.tensors)
      if (a.dtype == DType::F32 || a.dtype == DType::F64) sd[name] = a.to_tensor();
  }
  return from_state_dict(sd, path.string(), heads, layout);
}

ClipTextModel::Output ClipTextModel::forward(const std::vector<int64_t>& ids, int64_t batch,
                                             bool keep_blocks) const {
  NoGradGuard ng;
  const int64_t T = cfg_.context, W = cfg_.width, H = cfg_.heads, dh = W / H;
  M23_CHECK(batch >= 1 && static_cast<int64_t>(ids.size()) == batch * T,
            "ClipTextModel: {} ids for {} rows of context {}", ids.size(), batch, T);
  for (int64_t id : ids)
    M23_CHECK(id >= 0 && id < cfg_.vocab, "ClipTextModel: id {} outside the vocabulary of {}", id,
              cfg_.vocab);
  Tensor x = index_select(parameter("token_embedding.weight"), 0, ids).reshape({batch, T, W});
  x = add(x, parameter("positional_embedding"));
  // The causal mask: -inf above the diagonal (a token sees itself and the ones before it).
  Tensor causal = Tensor::zeros({T, T});
  for (int64_t i = 0; i < T; ++i)
    for (int64_t j = i + 1; j < T; ++j) causal.data()[i * T + j] = -std::numeric_limits<float>::infinity();
  const float scale = 1.0f / std::sqrt(static_cast<float>(dh));
  Output out;
  for (int64_t l = 0; l < cfg_.layers; ++l) {
    const std::string b = fmt::format("transformer.resblocks.{}.", l);
    const auto p = [&](const char* n) { return parameter(b + n); };
    Tensor h = layer_norm(x, p("ln_1.weight"), p("ln_1.bias"));
    const Tensor qkv = linear(h, p("attn.in_proj_weight"), p("attn.in_proj_bias"));  // (B, T, 3W)
    const auto heads_of = [&](int64_t k) {
      return qkv.slice(2, k * W, (k + 1) * W).reshape({batch, T, H, dh}).permute({0, 2, 1, 3});
    };
    const Tensor q = heads_of(0), k = heads_of(1), v = heads_of(2);
    const Tensor s = add(mul(matmul(q, k.transpose(2, 3)), scale), causal);  // (B, H, T, T)
    const Tensor a = matmul(softmax(s, -1), v).permute({0, 2, 1, 3}).reshape({batch, T, W});
    x = add(x, linear(a, p("attn.out_proj.weight"), p("attn.out_proj.bias")));
    h = layer_norm(x, p("ln_2.weight"), p("ln_2.bias"));
    h = linear(h, p("mlp.c_fc.weight"), p("mlp.c_fc.bias"));
    h = mul(h, sigmoid(mul(h, 1.702f)));
    x = add(x, linear(h, p("mlp.c_proj.weight"), p("mlp.c_proj.bias")));
    if (keep_blocks) out.blocks.push_back(x);
  }
  out.hidden = layer_norm(x, parameter("ln_final.weight"), parameter("ln_final.bias"));
  if (cfg_.embed_dim > 0) {
    std::vector<int64_t> rows(static_cast<size_t>(batch));
    for (int64_t r = 0; r < batch; ++r) {
      const auto first = ids.begin() + r * T;
      rows[static_cast<size_t>(r)] =
          r * T + (std::max_element(first, first + T) - first);  // the first largest
    }
    const Tensor eot = index_select(out.hidden.reshape({batch * T, W}), 0, rows);
    out.pooled = matmul(eot, parameter("text_projection"));
  }
  return out;
}

}  // namespace m23::nn
