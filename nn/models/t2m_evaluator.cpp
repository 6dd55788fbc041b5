#include "nn/models/t2m_evaluator.h"

#include <cfloat>
#include <vector>

#include "nn/modules/init.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::nn {

namespace {

// The original init_weight: xavier_normal_ weight, zero bias.
template <class L>
std::shared_ptr<L> xavier(std::shared_ptr<L> layer, Generator& gen) {
  Tensor w = layer->weight(), b = layer->bias();
  init::xavier_normal_(w, gen);
  if (b.defined()) init::zeros_(b);
  return layer;
}

// [Linear(2H, H), LayerNorm(H), LeakyReLU(0.2), Linear(H, out)], xavier-initialised.
std::shared_ptr<Sequential> co_output_net(int64_t hidden, int64_t out, Generator& gen) {
  auto s = std::make_shared<Sequential>();
  s->push_back(xavier(std::make_shared<Linear>(2 * hidden, hidden, gen), gen));
  s->push_back(std::make_shared<LayerNorm>(hidden));
  s->push_back(std::make_shared<LeakyReLU>(0.2f));
  s->push_back(xavier(std::make_shared<Linear>(hidden, out, gen), gen));
  return s;
}

// cat(h_n[0], h_n[1]) of the bidirectional GRU run from `hidden` (2, 1, H) repeated over the batch.
Tensor bigru_last(GRU& gru, const Tensor& emb, std::span<const int64_t> lengths, const Tensor& hidden) {
  const int64_t B = emb.size(0), H = gru.hidden_size();
  const Tensor h0 = hidden.expand({2, B, H});
  const GRUOutput o = gru.forward(emb, lengths, h0);
  return concat({o.h_n.select(0, 0), o.h_n.select(0, 1)}, -1);  // (B, 2H)
}

}  // namespace

// ---- MovementConvEncoder ----

MovementConvEncoder::MovementConvEncoder(int64_t input_size, int64_t hidden_size, int64_t output_size,
                                         Generator& gen, std::shared_ptr<Generator> dropout_gen)
    : UnaryModule("MovementConvEncoder") {
  main_ = register_module("main", std::make_shared<Sequential>());
  main_->push_back(xavier(std::make_shared<Conv1d>(input_size, hidden_size, 4, gen, 2, 1), gen));
  main_->push_back(std::make_shared<Dropout>(0.2f, dropout_gen));
  main_->push_back(std::make_shared<LeakyReLU>(0.2f));
  main_->push_back(xavier(std::make_shared<Conv1d>(hidden_size, output_size, 4, gen, 2, 1), gen));
  main_->push_back(std::make_shared<Dropout>(0.2f, dropout_gen));
  main_->push_back(std::make_shared<LeakyReLU>(0.2f));
  out_net_ = register_module("out_net", xavier(std::make_shared<Linear>(output_size, output_size, gen), gen));
}

Tensor MovementConvEncoder::forward(const Tensor& x) { return out_net_->forward(main_->forward(x)); }

// ---- MotionEncoderBiGRUCo ----

MotionEncoderBiGRUCo::MotionEncoderBiGRUCo(int64_t input_size, int64_t hidden_size, int64_t output_size,
                                           Generator& gen)
    : Module("MotionEncoderBiGRUCo") {
  input_emb_ =
      register_module("input_emb", xavier(std::make_shared<Linear>(input_size, hidden_size, gen), gen));
  gru_ = register_module("gru", std::make_shared<GRU>(hidden_size, hidden_size, gen, true));
  output_net_ = register_module("output_net", co_output_net(hidden_size, output_size, gen));
  hidden_ = register_parameter("hidden", randn({2, 1, hidden_size}, gen));
}

Tensor MotionEncoderBiGRUCo::forward(const Tensor& inputs, std::span<const int64_t> lengths) {
  M23_CHECK(inputs.defined() && inputs.ndim() == 3, "MotionEncoderBiGRUCo: inputs {} must be (B, T, {})",
            shape_str(inputs), input_emb_->in_features());
  return output_net_->forward(bigru_last(*gru_, input_emb_->forward(inputs), lengths, hidden_));
}

// ---- TextEncoderBiGRUCo ----

TextEncoderBiGRUCo::TextEncoderBiGRUCo(int64_t word_size, int64_t pos_size, int64_t hidden_size,
                                       int64_t output_size, Generator& gen)
    : Module("TextEncoderBiGRUCo") {
  pos_emb_ = register_module("pos_emb", xavier(std::make_shared<Linear>(pos_size, word_size, gen), gen));
  input_emb_ =
      register_module("input_emb", xavier(std::make_shared<Linear>(word_size, hidden_size, gen), gen));
  gru_ = register_module("gru", std::make_shared<GRU>(hidden_size, hidden_size, gen, true));
  output_net_ = register_module("output_net", co_output_net(hidden_size, output_size, gen));
  hidden_ = register_parameter("hidden", randn({2, 1, hidden_size}, gen));
}

Tensor TextEncoderBiGRUCo::forward(const Tensor& word_embs, const Tensor& pos_onehot,
                                   std::span<const int64_t> cap_lens) {
  M23_CHECK(word_embs.defined() && pos_onehot.defined() && word_embs.ndim() == 3 && pos_onehot.ndim() == 3 &&
                word_embs.size(0) == pos_onehot.size(0) && word_embs.size(1) == pos_onehot.size(1),
            "TextEncoderBiGRUCo: word_embs {} and pos_onehot {} must be (B, L, {}) and (B, L, {})",
            shape_str(word_embs), shape_str(pos_onehot), pos_emb_->out_features(), pos_emb_->in_features());
  const Tensor inputs = add(word_embs, pos_emb_->forward(pos_onehot));
  return output_net_->forward(bigru_last(*gru_, input_emb_->forward(inputs), cap_lens, hidden_));
}

// ---- T2MEvaluator ----

T2MEvaluatorConfig T2MEvaluatorConfig::tiny() {
  T2MEvaluatorConfig c;
  c.dim_pose = 12;
  c.movement_hidden = 16;
  c.movement_latent = 12;
  c.motion_hidden = 16;
  c.text_word = 10;
  c.text_pos = 5;
  c.text_hidden = 16;
  c.coemb = 8;
  return c;
}

T2MEvaluator::T2MEvaluator(const T2MEvaluatorConfig& cfg, Generator& gen,
                           std::shared_ptr<Generator> dropout_gen)
    : Module("T2MEvaluator"), cfg_(cfg) {
  M23_CHECK(cfg_.dim_pose > 4 && cfg_.movement_hidden > 0 && cfg_.movement_latent > 0 &&
                cfg_.motion_hidden > 0 && cfg_.text_word > 0 && cfg_.text_pos > 0 && cfg_.text_hidden > 0 &&
                cfg_.coemb > 0,
            "T2MEvaluator: every size must be positive and dim_pose > 4, got dim_pose={}", cfg_.dim_pose);
  M23_CHECK(cfg_.unit_length == 4,
            "T2MEvaluator: unit_length must be 4 (the movement encoder's two stride-2 convolutions), got {}",
            cfg_.unit_length);
  if (!dropout_gen) dropout_gen = std::make_shared<Generator>(gen.seed() ^ 0x7432ull);
  movement_ = register_module(
      "movement_encoder", std::make_shared<MovementConvEncoder>(cfg_.movement_input(), cfg_.movement_hidden,
                                                                cfg_.movement_latent, gen, dropout_gen));
  motion_ = register_module("motion_encoder", std::make_shared<MotionEncoderBiGRUCo>(
                                                  cfg_.movement_latent, cfg_.motion_hidden, cfg_.coemb, gen));
  text_ = register_module(
      "text_encoder",
      std::make_shared<TextEncoderBiGRUCo>(cfg_.text_word, cfg_.text_pos, cfg_.text_hidden, cfg_.coemb, gen));
}

Tensor T2MEvaluator::encode_motion(const Tensor& features, std::span<const int64_t> lengths) {
  M23_CHECK(features.defined() && features.ndim() == 3 && features.size(2) == cfg_.movement_input(),
            "T2MEvaluator::encode_motion: features {} must be (B, T, {}) (dim_pose {} without the 4 foot "
            "contacts)",
            shape_str(features), cfg_.movement_input(), cfg_.dim_pose);
  const int64_t B = features.size(0), T = features.size(1);
  M23_CHECK(static_cast<int64_t>(lengths.size()) == B,
            "T2MEvaluator::encode_motion: {} lengths for a batch of {}", lengths.size(), B);
  M23_CHECK(T >= cfg_.unit_length, "T2MEvaluator::encode_motion: {} frames, fewer than unit_length {}", T,
            cfg_.unit_length);
  std::vector<int64_t> steps(lengths.size());
  for (size_t b = 0; b < lengths.size(); ++b) {
    M23_CHECK(lengths[b] >= cfg_.unit_length && lengths[b] <= T,
              "T2MEvaluator::encode_motion: length {} of sample {} is outside [unit_length {}, T = {}]",
              lengths[b], b, cfg_.unit_length, T);
    steps[b] = lengths[b] / cfg_.unit_length;
  }
  const Tensor movements = movement_->forward(features);  // (B, T/4, movement_latent)
  return motion_->forward(movements, steps);
}

Tensor T2MEvaluator::encode_text(const Tensor& word_embs, const Tensor& pos_onehot,
                                 std::span<const int64_t> cap_lens) {
  return text_->forward(word_embs, pos_onehot, cap_lens);
}

// ---- contrastive loss ----

Tensor contrastive_loss(const Tensor& x1, const Tensor& x2, const Tensor& label, float margin) {
  M23_CHECK(x1.defined() && x2.defined() && label.defined(), "contrastive_loss: undefined input");
  M23_CHECK(x1.ndim() == 2 && x1.shape() == x2.shape() && label.ndim() == 1 && label.size(0) == x1.size(0),
            "contrastive_loss: x1 {} and x2 {} must be (B, E) and label {} (B)", shape_str(x1), shape_str(x2),
            shape_str(label));
  const Tensor d2 = sum(square(add(sub(x1, x2), 1e-6f)), {-1});  // (B), F.pairwise_distance squared
  const Tensor d = sqrt(d2);
  const Tensor hinge = clamp(rsub(margin, d), 0.0f, FLT_MAX);
  return mean(add(mul(rsub(1.0f, label), d2), mul(label, square(hinge))));
}

}  // namespace m23::nn
