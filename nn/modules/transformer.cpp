#include "nn/modules/transformer.h"

#include <string>
#include <utility>

#include "nn/kernels/attention.h"
#include "nn/kernels/view_attention.h"
#include "nn/modules/init.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::nn {

namespace {

// in_proj_weight (3D, D) xavier_uniform, in_proj_bias (3D) zeros, out_proj (D -> D) a Linear
// with its bias zeroed: torch.nn.MultiheadAttention._reset_parameters.
void init_attention(Module& m, int64_t dim, int64_t heads, Generator& gen, const char* type, Tensor& w,
                    Tensor& b, std::shared_ptr<Linear>& out_proj) {
  M23_CHECK(dim > 0 && heads > 0 && dim % heads == 0, "{}: heads={} must divide dim={}", type, heads, dim);
  w = m.register_parameter("in_proj_weight", Tensor::empty({3 * dim, dim}));
  b = m.register_parameter("in_proj_bias", Tensor::zeros({3 * dim}));
  init::xavier_uniform_(w, gen);
  out_proj = m.register_module("out_proj", std::make_shared<Linear>(dim, dim, gen));
  Tensor ob = out_proj->bias();
  init::zeros_(ob);
}

void check_mask(const Tensor& mask, int64_t n, int64_t l, const char* layer, const char* what) {
  if (!mask.defined()) return;
  M23_CHECK(mask.ndim() == 2 && mask.size(0) == n && mask.size(1) == l, "{}: {} must be ({}, {}), got {}",
            layer, what, n, l, mask.shape().str());
}

}  // namespace

// ---- MultiheadAttention ----

MultiheadAttention::MultiheadAttention(int64_t dim, int64_t heads, Generator& gen, float dropout,
                                       std::shared_ptr<Generator> dropout_gen)
    : Module("MultiheadAttention"),
      dim_(dim),
      heads_(heads),
      dropout_(dropout),
      dropout_gen_(std::move(dropout_gen)) {
  M23_CHECK(dropout_ >= 0.0f && dropout_ < 1.0f, "MultiheadAttention: dropout must be in [0, 1), got {}",
            dropout_);
  M23_CHECK(dropout_ == 0.0f || dropout_gen_,
            "MultiheadAttention: dropout {} needs a Generator (share the model's dropout generator)",
            dropout_);
  init_attention(*this, dim, heads, gen, "MultiheadAttention", in_proj_weight_, in_proj_bias_, out_proj_);
}

Tensor MultiheadAttention::forward(const Tensor& query_in, const Tensor& kv_in,
                                   const Tensor& key_padding_mask) {
  AttentionDropout drop;
  if (is_training() && dropout_ > 0.0f) drop = {dropout_, dropout_gen_.get()};
  return multihead_attention(query_in, kv_in, in_proj_weight_, in_proj_bias_, out_proj_->weight(),
                             out_proj_->bias(), heads_, key_padding_mask, drop);
}

AttentionMemory MultiheadAttention::project_memory(const Tensor& kv_in,
                                                   const Tensor& key_padding_mask) const {
  return nn::project_memory(kv_in, in_proj_weight_, in_proj_bias_, heads_, key_padding_mask);
}

Tensor MultiheadAttention::forward(const Tensor& query_in, const AttentionMemory& memory) {
  return multihead_attention(query_in, memory, in_proj_weight_, in_proj_bias_, out_proj_->weight(),
                             out_proj_->bias(), heads_);
}

// ---- ViewAttention ----

ViewAttention::ViewAttention(int64_t dim, int64_t heads, Generator& gen, float dropout,
                             std::shared_ptr<Generator> dropout_gen)
    : Module("ViewAttention"),
      dim_(dim),
      heads_(heads),
      dropout_(dropout),
      dropout_gen_(std::move(dropout_gen)) {
  M23_CHECK(dropout_ >= 0.0f && dropout_ < 1.0f, "ViewAttention: dropout must be in [0, 1), got {}",
            dropout_);
  M23_CHECK(dropout_ == 0.0f || dropout_gen_, "ViewAttention: dropout {} needs a Generator", dropout_);
  init_attention(*this, dim, heads, gen, "ViewAttention", in_proj_weight_, in_proj_bias_, out_proj_);
}

Tensor ViewAttention::forward(const Tensor& x) {
  if (is_training() && dropout_ > 0.0f)
    return view_attention_dropout(x, in_proj_weight_, in_proj_bias_, out_proj_->weight(), out_proj_->bias(),
                                  heads_, {dropout_, dropout_gen_.get()});
  return view_attention(x, in_proj_weight_, in_proj_bias_, out_proj_->weight(), out_proj_->bias(), heads_);
}

// ---- TransformerDecoderLayer ----

TransformerDecoderLayer::TransformerDecoderLayer(const DecoderLayerConfig& cfg,
                                                 std::shared_ptr<Generator> dropout_gen, const char* type)
    : Module(type), cfg_(cfg), dropout_gen_(std::move(dropout_gen)) {
  M23_CHECK(cfg_.dim > 0 && cfg_.ff > 0 && cfg_.heads > 0 && cfg_.dim % cfg_.heads == 0,
            "{}: dim={} ff={} heads={}: expected positive sizes, heads dividing dim", type, cfg_.dim, cfg_.ff,
            cfg_.heads);
}

TransformerDecoderLayer::TransformerDecoderLayer(const DecoderLayerConfig& cfg, Generator& gen,
                                                 std::shared_ptr<Generator> dropout_gen)
    : TransformerDecoderLayer(cfg, std::move(dropout_gen), "TransformerDecoderLayer") {
  build(gen);
}

// Registration order is torch's (TransformerDecoderLayer.__init__), so named_parameters() lists
// the parameters in the order of its state_dict.
void TransformerDecoderLayer::build(Generator& gen) {
  const int64_t D = cfg_.dim;
  self_attn_ = register_module(
      "self_attn", std::make_shared<MultiheadAttention>(D, cfg_.heads, gen, cfg_.dropout, dropout_gen_));
  multihead_attn_ = register_module(
      "multihead_attn", std::make_shared<MultiheadAttention>(D, cfg_.heads, gen, cfg_.dropout, dropout_gen_));
  linear1_ = register_module("linear1", std::make_shared<Linear>(D, cfg_.ff, gen));
  dropout_ = register_module("dropout", std::make_shared<Dropout>(cfg_.dropout, dropout_gen_));
  linear2_ = register_module("linear2", std::make_shared<Linear>(cfg_.ff, D, gen));
  norm1_ = register_module("norm1", std::make_shared<LayerNorm>(D));
  norm2_ = register_module("norm2", std::make_shared<LayerNorm>(D));
  norm3_ = register_module("norm3", std::make_shared<LayerNorm>(D));
  dropout1_ = register_module("dropout1", std::make_shared<Dropout>(cfg_.dropout, dropout_gen_));
  dropout2_ = register_module("dropout2", std::make_shared<Dropout>(cfg_.dropout, dropout_gen_));
  dropout3_ = register_module("dropout3", std::make_shared<Dropout>(cfg_.dropout, dropout_gen_));
}

Tensor TransformerDecoderLayer::forward(const Tensor& x, const Tensor& memory, const Tensor& tgt_pad,
                                        const Tensor& mem_pad) {
  return forward_impl(x, memory, tgt_pad, mem_pad, nullptr);
}

AttentionMemory TransformerDecoderLayer::project_memory(const Tensor& memory, const Tensor& mem_pad) const {
  M23_CHECK(memory.defined() && memory.ndim() == 3 && memory.size(2) == cfg_.dim,
            "{}: memory must be (N, M, {}), got {}", type_name(), cfg_.dim, shape_str(memory));
  check_mask(mem_pad, memory.size(0), memory.size(1), type_name().c_str(), "mem_pad");
  return multihead_attn_->project_memory(memory, mem_pad);
}

Tensor TransformerDecoderLayer::forward(const Tensor& x, const AttentionMemory& memory,
                                        const Tensor& tgt_pad) {
  return forward_impl(x, Tensor(), tgt_pad, Tensor(), &memory);
}

Tensor TransformerDecoderLayer::forward_impl(const Tensor& x, const Tensor& memory, const Tensor& tgt_pad,
                                             const Tensor& mem_pad, const AttentionMemory* projected) {
  const char* layer = type_name().c_str();
  M23_CHECK(x.defined() && x.ndim() == 3 && x.size(2) == cfg_.dim, "{}: x must be (N, L, {}), got {}", layer,
            cfg_.dim, shape_str(x));
  if (projected) {
    M23_CHECK(projected->sequences() == x.size(0), "{}: the projected memory has {} sequences, x {}", layer,
              projected->sequences(), x.shape().str());
  } else {
    M23_CHECK(
        memory.defined() && memory.ndim() == 3 && memory.size(0) == x.size(0) && memory.size(2) == cfg_.dim,
        "{}: memory must be ({}, M, {}) for x {}, got {}", layer, x.size(0), cfg_.dim, x.shape().str(),
        shape_str(memory));
    check_mask(mem_pad, memory.size(0), memory.size(1), layer, "mem_pad");
  }
  check_mask(tgt_pad, x.size(0), x.size(1), layer, "tgt_pad");
  Tensor h = norm1_->forward(x + dropout1_->forward(self_attn_->forward(x, x, tgt_pad)));
  const Tensor cross =
      projected ? multihead_attn_->forward(h, *projected) : multihead_attn_->forward(h, memory, mem_pad);
  h = norm2_->forward(h + dropout2_->forward(cross));
  Tensor ff;
  if (dropout_->is_training() && dropout_->p() > 0.0f) {
    ff = linear2_->forward(dropout_->forward(gelu(linear1_->forward(h))));
  } else {  // no dropout between them: one fused op that keeps only linear1's output for backward
    ff = gelu_linear(linear1_->forward(h), linear2_->weight(), linear2_->bias());
  }
  return norm3_->forward(h + dropout3_->forward(ff));
}

// ---- MVTransformerDecoderLayer ----

MVTransformerDecoderLayer::MVTransformerDecoderLayer(const DecoderLayerConfig& cfg, Generator& gen,
                                                     std::shared_ptr<Generator> dropout_gen)
    : TransformerDecoderLayer(cfg, std::move(dropout_gen), "MVTransformerDecoderLayer") {
  // The peer's order: mv_norm, mv_attn, mv_linear, then the decoder layer's modules.
  mv_norm_ = register_module("mv_norm", std::make_shared<LayerNorm>(cfg_.dim));
  mv_attn_ = register_module(
      "mv_attn", std::make_shared<ViewAttention>(cfg_.dim, cfg_.heads, gen, cfg_.view_dropout, dropout_gen_));
  mv_linear_ = register_module("mv_linear", std::make_shared<Linear>(cfg_.dim, cfg_.dim, gen));
  Tensor w = mv_linear_->weight(), b = mv_linear_->bias();
  init::zeros_(w);
  init::zeros_(b);
  mv_dropout_ = register_module("mv_dropout", std::make_shared<Dropout>(cfg_.dropout, dropout_gen_));
  build(gen);
}

Tensor MVTransformerDecoderLayer::forward(const Tensor& x, const Tensor& memory, const Tensor& tgt_pad,
                                          const Tensor& mem_pad) {
  M23_CHECK(x.defined() && x.ndim() == 4 && x.size(3) == cfg_.dim,
            "MVTransformerDecoderLayer: x must be (B, V, L, {}), got {}", cfg_.dim, shape_str(x));
  const int64_t B = x.size(0), V = x.size(1), L = x.size(2), D = cfg_.dim;
  const Tensor h =
      TransformerDecoderLayer::forward(view_block(x).reshape({B * V, L, D}), memory, tgt_pad, mem_pad);
  return h.reshape({B, V, L, D});
}

Tensor MVTransformerDecoderLayer::forward(const Tensor& x, const AttentionMemory& memory,
                                          const Tensor& tgt_pad) {
  M23_CHECK(x.defined() && x.ndim() == 4 && x.size(3) == cfg_.dim,
            "MVTransformerDecoderLayer: x must be (B, V, L, {}), got {}", cfg_.dim, shape_str(x));
  const int64_t B = x.size(0), V = x.size(1), L = x.size(2), D = cfg_.dim;
  const Tensor h = TransformerDecoderLayer::forward(view_block(x).reshape({B * V, L, D}), memory, tgt_pad);
  return h.reshape({B, V, L, D});
}

Tensor MVTransformerDecoderLayer::view_block(const Tensor& x) {
  return x + mv_norm_->forward(mv_linear_->forward(mv_dropout_->forward(mv_attn_->forward(x))));
}

// ---- TransformerEncoderLayer ----

TransformerEncoderLayer::TransformerEncoderLayer(const DecoderLayerConfig& cfg, Generator& gen,
                                                 std::shared_ptr<Generator> dropout_gen)
    : Module("TransformerEncoderLayer"), cfg_(cfg) {
  M23_CHECK(cfg_.dim > 0 && cfg_.ff > 0 && cfg_.heads > 0 && cfg_.dim % cfg_.heads == 0,
            "TransformerEncoderLayer: dim={} ff={} heads={}: expected positive sizes, heads dividing dim",
            cfg_.dim, cfg_.ff, cfg_.heads);
  const int64_t D = cfg_.dim;
  // torch.nn.TransformerEncoderLayer.__init__'s order (its state_dict order).
  self_attn_ = register_module(
      "self_attn", std::make_shared<MultiheadAttention>(D, cfg_.heads, gen, cfg_.dropout, dropout_gen));
  linear1_ = register_module("linear1", std::make_shared<Linear>(D, cfg_.ff, gen));
  dropout_ = register_module("dropout", std::make_shared<Dropout>(cfg_.dropout, dropout_gen));
  linear2_ = register_module("linear2", std::make_shared<Linear>(cfg_.ff, D, gen));
  norm1_ = register_module("norm1", std::make_shared<LayerNorm>(D));
  norm2_ = register_module("norm2", std::make_shared<LayerNorm>(D));
  dropout1_ = register_module("dropout1", std::make_shared<Dropout>(cfg_.dropout, dropout_gen));
  dropout2_ = register_module("dropout2", std::make_shared<Dropout>(cfg_.dropout, dropout_gen));
}

Tensor TransformerEncoderLayer::forward(const Tensor& x, const Tensor& key_padding_mask) {
  M23_CHECK(x.defined() && x.ndim() == 3 && x.size(2) == cfg_.dim,
            "TransformerEncoderLayer: x must be (N, L, {}), got {}", cfg_.dim, shape_str(x));
  check_mask(key_padding_mask, x.size(0), x.size(1), "TransformerEncoderLayer", "key_padding_mask");
  const Tensor h = norm1_->forward(x);  // the same tensor as query and key/value: fused self-attention
  Tensor y = x + dropout1_->forward(self_attn_->forward(h, h, key_padding_mask));
  const Tensor ff = linear2_->forward(dropout_->forward(gelu(linear1_->forward(norm2_->forward(y)))));
  return y + dropout2_->forward(ff);
}

}  // namespace m23::nn
