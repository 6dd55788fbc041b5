#include "nn/models/denoiser.h"

#include <fmt/format.h>

#include <numeric>

#include "nn/modules/init.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::nn {

DenoiserConfig DenoiserConfig::preset(const std::string& name, bool multiview) {
  DenoiserConfig c;
  c.multiview = multiview;
  if (name == "paper") return c;
  if (name == "small") {
    c.dim = 128;
    c.layers = 4;
    c.heads = 4;
    c.ff = 256;
    return c;
  }
  throw Error(fmt::format("unknown model config '{}' (known: paper, small)", name));
}

std::string DenoiserConfig::str() const {
  std::string s =
      fmt::format("{} {}x{} h{} ff{} dropout {:g}", multiview ? "mv" : "2d", layers, dim, heads, ff, dropout);
  if (multiview && view_dropout > 0) s += fmt::format(" view-dropout {:g}", view_dropout);
  return s;
}

namespace {

// A named holder of child modules (torch's InputProcess / OutputProcess / ModuleList / ...).
std::shared_ptr<Module> holder(const char* type) { return std::make_shared<Module>(type); }

}  // namespace

Denoiser::Denoiser(const DenoiserConfig& cfg, Generator& gen, std::shared_ptr<Generator> dropout_gen)
    : Module(cfg.multiview ? "MDM2DMV" : "MDM2D"), cfg_(cfg), dropout_gen_(std::move(dropout_gen)) {
  M23_CHECK(cfg.channels >= 3 && cfg.dim >= 2 && cfg.layers >= 1 && cfg.heads >= 1 &&
                cfg.dim % cfg.heads == 0 && cfg.ff >= 1 && cfg.text_dim >= 1 && cfg.cam_dim >= 1 &&
                cfg.max_len >= 2,
            "{}: invalid config {} (channels {}, text {}, cam {})", type_name(), cfg.str(), cfg.channels,
            cfg.text_dim, cfg.cam_dim);
  M23_CHECK(cfg.dropout >= 0 && cfg.dropout < 1, "{}: dropout must be in [0, 1), got {}", type_name(),
            cfg.dropout);
  M23_CHECK(cfg.view_dropout >= 0 && cfg.view_dropout < 1, "{}: view dropout must be in [0, 1), got {}",
            type_name(), cfg.view_dropout);
  M23_CHECK((cfg.dropout == 0 && cfg.view_dropout == 0) || dropout_gen_ != nullptr,
            "{}: dropout {} / view dropout {} needs a dropout generator", type_name(), cfg.dropout,
            cfg.view_dropout);
  // The published registration order: input_process, embed_text, embed_cam, (sequence_pos_encoder,)
  // embed_timestep, seqTransDecoder, output_process, root_process.
  auto in = register_module("input_process", holder("InputProcess"));
  input_ = in->register_module("poseEmbedding", std::make_shared<Linear>(cfg.channels, cfg.dim, gen));
  embed_text_ = register_module("embed_text", std::make_shared<Linear>(cfg.text_dim, cfg.dim, gen));
  if (cfg.multiview) {
    embed_cam_ = register_module("embed_cam", std::make_shared<Linear>(cfg.cam_dim, cfg.dim, gen));
    Tensor w = embed_cam_->weight(), b = embed_cam_->bias();
    init::zeros_(w);  // zero_module in the published code: a fresh camera embedding adds nothing
    init::zeros_(b);
  }
  pe_ = register_module("sequence_pos_encoder", std::make_shared<PositionalEncoding>(
                                                    cfg.dim, cfg.max_len, cfg.dropout, dropout_gen_));
  embed_timestep_ = register_module("embed_timestep", std::make_shared<TimestepEmbedder>(cfg.dim, pe_, gen));
  auto dec = register_module("seqTransDecoder", holder("TransformerDecoder"));
  auto list = dec->register_module("layers", holder("ModuleList"));
  const DecoderLayerConfig lc{cfg.dim, cfg.heads, cfg.ff, cfg.dropout,
                              cfg.multiview ? cfg.view_dropout : 0.0f};
  for (int64_t i = 0; i < cfg.layers; ++i) {
    if (cfg.multiview)
      mv_layers_.push_back(list->register_module(
          std::to_string(i), std::make_shared<MVTransformerDecoderLayer>(lc, gen, dropout_gen_)));
    else
      layers_.push_back(list->register_module(
          std::to_string(i), std::make_shared<TransformerDecoderLayer>(lc, gen, dropout_gen_)));
  }
  auto out = register_module("output_process", holder("OutputProcess"));
  output_ = out->register_module("poseFinal", std::make_shared<Linear>(cfg.dim, cfg.channels, gen));
  if (cfg.multiview) {
    auto root = register_module("root_process", holder("OutputProcess"));
    root_ = root->register_module("poseFinal", std::make_shared<Linear>(cfg.dim, 2, gen));
  }
}

void Denoiser::check_inputs(const Tensor& x, std::span<const int64_t> t, std::span<const int64_t> length,
                            const Tensor& cam) const {
  const char* me = type_name().c_str();
  M23_CHECK(x.defined() && x.ndim() == 4 && x.size(2) == cfg_.channels, "{}: x must be (B, V, {}, F), got {}",
            me, cfg_.channels, shape_str(x));
  const int64_t B = x.size(0), V = x.size(1), F = x.size(3), L = F + 1;
  M23_CHECK(B >= 1 && V >= 1 && F >= 1, "{}: x {} has an empty dimension", me, x.shape());
  M23_CHECK(L <= cfg_.max_len, "{}: {} frames exceed the positional table ({} rows)", me, F, cfg_.max_len);
  M23_CHECK(static_cast<int64_t>(t.size()) == B && static_cast<int64_t>(length.size()) == B,
            "{}: t and length need {} entries (the batch), got {} and {}", me, B, t.size(), length.size());
  for (int64_t b = 0; b < B; ++b)
    M23_CHECK(length[b] >= 1 && length[b] <= F, "{}: length[{}] = {} outside [1, {}]", me, b, length[b], F);
  if (cam.defined()) {
    M23_CHECK(cfg_.multiview, "{}: the 2D model takes no camera embedding", me);
    M23_CHECK(cam.shape() == Shape({B, V, cfg_.cam_dim}), "{}: cam must be ({}, {}, {}), got {}", me, B, V,
              cfg_.cam_dim, cam.shape());
  }
}

// Tokens: [time token (+ camera); frames] + pe, then dropout. (B, V, L, D)
Tensor Denoiser::tokens(const Tensor& x, std::span<const int64_t> t, const Tensor& cam) {
  const int64_t B = x.size(0), V = x.size(1), L = x.size(3) + 1, D = cfg_.dim;
  Tensor frames = input_->forward(x.permute({0, 1, 3, 2}).contiguous());  // (B, V, F, D)
  Tensor emb = embed_timestep_->forward(t).unsqueeze(1).expand({B, V, D});
  if (cam.defined()) emb = emb + embed_cam_->forward(cam);
  std::vector<int64_t> pos(static_cast<size_t>(L));
  std::iota(pos.begin(), pos.end(), int64_t{0});
  Tensor seq = concat({emb.unsqueeze(2).contiguous(), frames}, 2) + pe_->rows(pos);
  return pe_->dropout().forward(seq);
}

// 1 = ignore the key: frames >= length of each (sample, view) row.
Tensor Denoiser::frame_padding(int64_t B, int64_t V, int64_t L, std::span<const int64_t> length) const {
  Tensor tgt_pad = Tensor::zeros({B * V, L});
  for (int64_t b = 0; b < B; ++b)
    for (int64_t v = 0; v < V; ++v)
      for (int64_t l = length[b] + 1; l < L; ++l) tgt_pad.data()[(b * V + v) * L + l] = 1.f;
  return tgt_pad;
}

std::pair<Tensor, Tensor> Denoiser::text_memory(const Tensor& text, std::span<const int64_t> text_len,
                                                int64_t V) {
  const char* me = type_name().c_str();
  M23_CHECK(text.defined() && text.ndim() == 3 && text.size(2) == cfg_.text_dim,
            "{}: text must be (B, M, {}), got {}", me, cfg_.text_dim, shape_str(text));
  const int64_t B = text.size(0), M = text.size(1);
  M23_CHECK(static_cast<int64_t>(text_len.size()) == B, "{}: text_len needs {} entries (the batch), got {}",
            me, B, text_len.size());
  Tensor mem_pad = Tensor::zeros({B * V, M});
  std::vector<int64_t> rows(static_cast<size_t>(B * V));
  for (int64_t b = 0; b < B; ++b) {
    M23_CHECK(text_len[b] >= 0 && text_len[b] <= M, "{}: text_len[{}] = {} outside [0, {}]", me, b,
              text_len[b], M);
    for (int64_t v = 0; v < V; ++v) {
      const int64_t n = b * V + v;
      rows[static_cast<size_t>(n)] = b;
      for (int64_t m = text_len[b]; m < M; ++m) mem_pad.data()[n * M + m] = 1.f;
    }
  }
  Tensor memory = embed_text_->forward(text);  // (B, M, D)
  if (V > 1) memory = index_select(memory, 0, rows);
  return {memory, mem_pad};
}

Tensor Denoiser::heads(const Tensor& seq) {
  const int64_t L = seq.size(2);
  const Tensor latent = seq.slice(2, 1, L).contiguous();  // (B, V, F, D)
  Tensor out = output_->forward(latent);                  // (B, V, F, C)
  if (cfg_.multiview) out = concat({out.slice(3, 0, cfg_.channels - 2), root_->forward(latent)}, 3);
  return out.permute({0, 1, 3, 2}).contiguous();
}

Tensor Denoiser::forward(const Tensor& x, std::span<const int64_t> t, const Tensor& text,
                         std::span<const int64_t> text_len, std::span<const int64_t> length,
                         const Tensor& cam) {
  check_inputs(x, t, length, cam);
  const int64_t B = x.size(0), V = x.size(1), L = x.size(3) + 1, D = cfg_.dim;
  M23_CHECK(text.defined() && text.ndim() == 3 && text.size(0) == B, "{}: text must be ({}, M, {}), got {}",
            type_name(), B, cfg_.text_dim, shape_str(text));
  Tensor seq = tokens(x, t, cam);
  const Tensor tgt_pad = frame_padding(B, V, L, length);
  const auto [memory, mem_pad] = text_memory(text, text_len, V);
  if (cfg_.multiview) {
    for (auto& layer : mv_layers_) seq = layer->forward(seq, memory, tgt_pad, mem_pad);
  } else {
    Tensor s = seq.reshape({B * V, L, D});
    for (auto& layer : layers_) s = layer->forward(s, memory, tgt_pad, mem_pad);
    seq = s.reshape({B, V, L, D});
  }
  return heads(seq);
}

DenoiserText Denoiser::encode_text(const Tensor& text, std::span<const int64_t> text_len, int64_t views) {
  M23_CHECK(views >= 1, "{}: encode_text for {} views", type_name(), views);
  NoGradGuard ng;
  const auto [memory, mem_pad] = text_memory(text, text_len, views);
  DenoiserText out;
  out.batch = text.size(0);
  out.views = views;
  if (cfg_.multiview)
    for (auto& layer : mv_layers_) out.layers.push_back(layer->project_memory(memory, mem_pad));
  else
    for (auto& layer : layers_) out.layers.push_back(layer->project_memory(memory, mem_pad));
  return out;
}

Tensor Denoiser::forward(const Tensor& x, std::span<const int64_t> t, const DenoiserText& text,
                         std::span<const int64_t> length, const Tensor& cam) {
  check_inputs(x, t, length, cam);
  const int64_t B = x.size(0), V = x.size(1), L = x.size(3) + 1, D = cfg_.dim;
  M23_CHECK(text.batch == B && text.views == V && text.layers.size() == static_cast<size_t>(cfg_.layers),
            "{}: the encoded text is for {} samples x {} views ({} layers), x {} has {} x {}", type_name(),
            text.batch, text.views, text.layers.size(), x.shape(), B, V);
  Tensor seq = tokens(x, t, cam);
  const Tensor tgt_pad = frame_padding(B, V, L, length);
  if (cfg_.multiview) {
    for (size_t i = 0; i < mv_layers_.size(); ++i) seq = mv_layers_[i]->forward(seq, text.layers[i], tgt_pad);
  } else {
    Tensor s = seq.reshape({B * V, L, D});
    for (size_t i = 0; i < layers_.size(); ++i) s = layers_[i]->forward(s, text.layers[i], tgt_pad);
    seq = s.reshape({B, V, L, D});
  }
  return heads(seq);
}

void Denoiser::freeze_base(bool text_path) {
  M23_CHECK(cfg_.multiview, "{}: only the multi-view model has a frozen base", type_name());
  set_trainable(false);
  for (auto& layer : mv_layers_) {
    for (const char* part : {"mv_norm", "mv_attn", "mv_linear"}) layer->submodule(part).set_trainable(true);
    if (text_path) layer->submodule("multihead_attn").set_trainable(true);
  }
  embed_cam_->set_trainable(true);
  root_->set_trainable(true);
  if (text_path) embed_text_->set_trainable(true);
}

void Denoiser::init_root_from_output() {
  M23_CHECK(cfg_.multiview, "{}: only the multi-view model has a root head", type_name());
  const int64_t C = cfg_.channels, D = cfg_.dim;
  NoGradGuard g;
  Tensor w = root_->weight(), b = root_->bias();
  w.copy_(output_->weight().slice(0, C - 2, C).contiguous().reshape({2, D}));
  b.copy_(output_->bias().slice(0, C - 2, C).contiguous());
}

}  // namespace m23::nn
