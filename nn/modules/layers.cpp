#include "nn/modules/layers.h"

#include <cmath>

#include "nn/modules/init.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::nn {

namespace {

// Checks that x is defined, has at least one dim, and its last dim is `d`.
void check_last_dim(const Tensor& x, int64_t d, const std::string& layer) {
  M23_CHECK(x.defined(), "{}: undefined input", layer);
  M23_CHECK(x.ndim() >= 1 && x.size(-1) == d, "{}: input {} must have last dim {}, got {}", layer,
            shape_str(x), d, x.ndim() >= 1 ? std::to_string(x.size(-1)) : std::string("a 0-d tensor"));
}

}  // namespace

// ---- Linear ----

Linear::Linear(int64_t in_features, int64_t out_features, Generator& gen, bool bias)
    : UnaryModule("Linear"), in_(in_features), out_(out_features) {
  M23_CHECK(in_ > 0 && out_ > 0, "Linear: features must be positive, got in={} out={}", in_, out_);
  weight_ = register_parameter("weight", Tensor::empty({out_, in_}));
  if (bias) bias_ = register_parameter("bias", Tensor::empty({out_}));
  init::linear_default_(weight_, bias_, gen);
}

std::string Linear::describe() const {
  return fmt::format("Linear({} -> {}{})", in_, out_, bias_.defined() ? "" : ", no bias");
}

Tensor Linear::forward(const Tensor& x) {
  check_last_dim(x, in_, describe());
  return linear(x, weight_, bias_);
}

// ---- LayerNorm ----

LayerNorm::LayerNorm(int64_t dim, float eps) : UnaryModule("LayerNorm"), dim_(dim), eps_(eps) {
  M23_CHECK(dim_ > 0, "LayerNorm: dim must be positive, got {}", dim_);
  M23_CHECK(eps_ > 0.0f, "LayerNorm: eps must be positive, got {}", eps_);
  weight_ = register_parameter("weight", Tensor::ones({dim_}));
  bias_ = register_parameter("bias", Tensor::zeros({dim_}));
}

Tensor LayerNorm::forward(const Tensor& x) {
  check_last_dim(x, dim_, fmt::format("LayerNorm({})", dim_));
  return layer_norm(x, weight_, bias_, eps_);
}

// ---- Dropout ----

Dropout::Dropout(float p, std::shared_ptr<Generator> gen) : UnaryModule("Dropout"), p_(p) {
  M23_CHECK(p_ >= 0.0f && p_ < 1.0f, "Dropout: probability must be in [0, 1), got {}", p_);
  set_generator(std::move(gen));
}

void Dropout::set_generator(std::shared_ptr<Generator> gen) {
  M23_CHECK(gen != nullptr || p_ == 0.0f,
            "Dropout({}): a Generator is required when p > 0 (share the model's dropout generator)", p_);
  gen_ = std::move(gen);
}

Tensor Dropout::forward(const Tensor& x) {
  M23_CHECK(x.defined(), "Dropout({}): undefined input", p_);
  if (!is_training() || p_ == 0.0f) return x;
  return dropout(x, p_, true, *gen_);
}

// ---- activations ----

Tensor GELU::forward(const Tensor& x) {
  M23_CHECK(x.defined(), "GELU: undefined input");
  return gelu(x);
}

Tensor SiLU::forward(const Tensor& x) {
  M23_CHECK(x.defined(), "SiLU: undefined input");
  return silu(x);
}

Tensor LeakyReLU::forward(const Tensor& x) {
  M23_CHECK(x.defined(), "LeakyReLU({}): undefined input", slope_);
  return leaky_relu(x, slope_);
}

// ---- MLP ----

MLP::MLP(int64_t in, int64_t hidden, int64_t out, Generator& gen, Activation act) : Sequential("MLP") {
  fc1_ = push_back(std::make_shared<Linear>(in, hidden, gen));
  if (act == Activation::GELU)
    push_back(std::make_shared<GELU>());
  else
    push_back(std::make_shared<SiLU>());
  fc2_ = push_back(std::make_shared<Linear>(hidden, out, gen));
}

// ---- Embedding ----

Embedding::Embedding(int64_t num, int64_t dim, Generator& gen, float std) : Module("Embedding"), num_(num) {
  M23_CHECK(num > 0 && dim > 0, "Embedding: sizes must be > 0, got ({}, {})", num, dim);
  Tensor w = randn({num, dim}, gen);
  if (std != 1.0f) {
    NoGradGuard ng;
    w = mul(w, std).contiguous();
  }
  weight_ = register_parameter("weight", w.detach());
}

Tensor Embedding::forward(const std::vector<int64_t>& ids) {
  for (size_t i = 0; i < ids.size(); ++i)
    M23_CHECK(ids[i] >= 0 && ids[i] < num_, "Embedding: id {} (position {}) outside [0, {})", ids[i], i,
              num_);
  return index_select(weight_, 0, ids);
}

// ---- PositionalEncoding ----

PositionalEncoding::PositionalEncoding(int64_t dim, int64_t max_len, float dropout_p,
                                       std::shared_ptr<Generator> gen)
    : Module("PositionalEncoding"), dim_(dim), max_len_(max_len) {
  M23_CHECK(dim_ > 0 && dim_ % 2 == 0, "PositionalEncoding: dim must be positive and even, got {}", dim_);
  M23_CHECK(max_len_ > 0, "PositionalEncoding: max_len must be positive, got {}", max_len_);
  dropout_ = register_module("dropout", std::make_shared<Dropout>(dropout_p, std::move(gen)));
  // The float32 arithmetic of the reference: the scalar -ln(10000)/D rounded to float, 2i * it in
  // float, exp in float; pos * div in float, then sin / cos (computed in double and rounded).
  pe_ = Tensor::empty({max_len_, dim_});
  float* pe = pe_.data();
  const float c = static_cast<float>(-std::log(10000.0) / static_cast<double>(dim_));
  for (int64_t i = 0; i < dim_ / 2; ++i) {
    const float div = static_cast<float>(std::exp(static_cast<double>(static_cast<float>(2 * i) * c)));
    for (int64_t p = 0; p < max_len_; ++p) {
      const double a = static_cast<double>(static_cast<float>(p) * div);
      pe[p * dim_ + 2 * i] = static_cast<float>(std::sin(a));
      pe[p * dim_ + 2 * i + 1] = static_cast<float>(std::cos(a));
    }
  }
}

void PositionalEncoding::set_pe(const Tensor& table, double tolerance) {
  M23_CHECK(table.defined() && table.numel() == pe_.numel() &&
                (table.ndim() == 2 || (table.ndim() == 3 && table.size(1) == 1)) && table.size(0) == max_len_,
            "PositionalEncoding: a table of shape {} for ({}, {}) (or ({}, 1, {}))", shape_str(table),
            max_len_, dim_, max_len_, dim_);
  const Tensor t = table.reshape({max_len_, dim_}).contiguous();
  double err = 0;
  for (int64_t i = 0; i < pe_.numel(); ++i) {
    const double d = std::abs(static_cast<double>(t.data()[i]) - pe_.data()[i]);
    err = std::isfinite(d) ? std::max(err, d) : INFINITY;
  }
  M23_CHECK(err <= tolerance,
            "PositionalEncoding: the table differs from the sinusoidal one by {:.3g} (> {:.3g})", err,
            tolerance);
  pe_ = t.clone();
}

Tensor PositionalEncoding::forward(const Tensor& x) {
  const std::string me = fmt::format("PositionalEncoding(D={}, max_len={})", dim_, max_len_);
  check_last_dim(x, dim_, me);
  M23_CHECK(x.ndim() >= 2, "{}: input {} must be (L, ..., D)", me, shape_str(x));
  const int64_t L = x.size(0);
  M23_CHECK(L <= max_len_, "{}: sequence length {} (input {}) exceeds max_len", me, L, shape_str(x));
  Shape s;  // (L, 1, ..., 1, D)
  s.push_back(L);
  for (int d = 1; d < x.ndim() - 1; ++d) s.push_back(1);
  s.push_back(dim_);
  return dropout_->forward(add(x, pe_.slice(0, 0, L).view(s)));
}

Tensor PositionalEncoding::rows(std::span<const int64_t> t) const {
  for (size_t i = 0; i < t.size(); ++i)
    M23_CHECK(t[i] >= 0 && t[i] < max_len_, "PositionalEncoding: position t[{}] = {} outside [0, {})", i,
              t[i], max_len_);
  return index_select(pe_, 0, t);
}

// ---- TimestepEmbedder ----

TimestepEmbedder::TimestepEmbedder(int64_t dim, std::shared_ptr<const PositionalEncoding> pe, Generator& gen)
    : Module("TimestepEmbedder"), dim_(dim), pe_(std::move(pe)) {
  M23_CHECK(pe_ != nullptr, "TimestepEmbedder: null positional encoding");
  M23_CHECK(pe_->dim() == dim_, "TimestepEmbedder: dim {} but the positional encoding has dim {}", dim_,
            pe_->dim());
  time_embed_ = register_module("time_embed", std::make_shared<MLP>(dim_, dim_, dim_, gen, Activation::SiLU));
}

Tensor TimestepEmbedder::forward(std::span<const int64_t> t) {
  M23_CHECK(!t.empty(), "TimestepEmbedder(D={}): no timesteps", dim_);
  return time_embed_->forward(pe_->rows(t));
}

}  // namespace m23::nn
