#include "nn/recurrent.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "nn/init.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::nn {

namespace {

std::string shape_of(const Tensor& t) { return t.defined() ? t.shape().str() : std::string("undefined"); }

}  // namespace

// ---- Conv1d ----

Conv1d::Conv1d(int64_t in_channels, int64_t out_channels, int64_t kernel_size, Generator& gen, int64_t stride,
               int64_t padding, bool bias)
    : UnaryModule("Conv1d"),
      in_(in_channels),
      out_(out_channels),
      k_(kernel_size),
      stride_(stride),
      pad_(padding) {
  M23_CHECK(in_ > 0 && out_ > 0 && k_ > 0,
            "Conv1d: channels and kernel size must be positive, got in={} out={} k={}", in_, out_, k_);
  M23_CHECK(stride_ > 0 && pad_ >= 0,
            "Conv1d: stride must be positive and padding >= 0, got stride={} padding={}", stride_, pad_);
  weight_ = register_parameter("weight", Tensor::empty({out_, in_, k_}));
  if (bias) bias_ = register_parameter("bias", Tensor::empty({out_}));
  // nn.Conv1d.reset_parameters: kaiming_uniform_(a=sqrt(5)) = U(-1/sqrt(fan_in), 1/sqrt(fan_in)), bias alike.
  const float b = static_cast<float>(1.0 / std::sqrt(static_cast<double>(in_ * k_)));
  init::uniform_(weight_, -b, b, gen);
  if (bias) init::uniform_(bias_, -b, b, gen);
}

std::string Conv1d::describe() const {
  return fmt::format("Conv1d({} -> {}, k={}, s={}, p={}{})", in_, out_, k_, stride_, pad_,
                     bias_.defined() ? "" : ", no bias");
}

int64_t Conv1d::output_length(int64_t T) const {
  const int64_t span = T + 2 * pad_ - k_;
  M23_CHECK(span >= 0, "{}: input length {} is shorter than the kernel (with padding)", describe(), T);
  return span / stride_ + 1;
}

Tensor Conv1d::forward(const Tensor& x) {
  M23_CHECK(x.defined(), "{}: undefined input", describe());
  M23_CHECK(x.ndim() == 3 && x.size(2) == in_, "{}: input {} must be (B, T, {})", describe(), shape_of(x),
            in_);
  const int64_t B = x.size(0), T = x.size(1);
  const int64_t To = output_length(T);
  Tensor xp = x;  // (B, T + 2p, Cin)
  if (pad_ > 0) {
    const Tensor z = Tensor::zeros({B, pad_, in_});
    xp = concat({z, x, z}, 1);
  }
  // im2col: row t*K + k of `cols` is xp[:, t*stride + k], so cols (B, To, K*Cin) has the taps of output
  // t in the order (k, c); the weight (Cout, Cin, K) is permuted to (Cout, K, Cin) to match.
  std::vector<int64_t> idx(static_cast<size_t>(To * k_));
  for (int64_t t = 0; t < To; ++t)
    for (int64_t k = 0; k < k_; ++k) idx[static_cast<size_t>(t * k_ + k)] = t * stride_ + k;
  const Tensor cols = index_select(xp, 1, idx).view({B, To, k_ * in_});
  const Tensor w = weight_.permute({0, 2, 1}).reshape({out_, k_ * in_});
  return linear(cols, w, bias_);
}

// ---- GRU ----

GRU::GRU(int64_t input_size, int64_t hidden_size, Generator& gen, bool bidirectional)
    : Module("GRU"), in_(input_size), hidden_(hidden_size), bidir_(bidirectional) {
  M23_CHECK(in_ > 0 && hidden_ > 0, "GRU: sizes must be positive, got input_size={} hidden_size={}", in_,
            hidden_);
  const float b = static_cast<float>(1.0 / std::sqrt(static_cast<double>(hidden_)));
  for (int d = 0; d < num_directions(); ++d) {
    const std::string sfx = d == 0 ? "" : "_reverse";
    Direction& r = dir_[d];
    r.w_ih = register_parameter("weight_ih_l0" + sfx, Tensor::empty({3 * hidden_, in_}));
    r.w_hh = register_parameter("weight_hh_l0" + sfx, Tensor::empty({3 * hidden_, hidden_}));
    r.b_ih = register_parameter("bias_ih_l0" + sfx, Tensor::empty({3 * hidden_}));
    r.b_hh = register_parameter("bias_hh_l0" + sfx, Tensor::empty({3 * hidden_}));
    // nn.GRU.reset_parameters: every parameter ~ U(-1/sqrt(H), 1/sqrt(H)), in registration order.
    for (Tensor* p : {&r.w_ih, &r.w_hh, &r.b_ih, &r.b_hh}) init::uniform_(*p, -b, b, gen);
  }
}

std::string GRU::describe() const {
  return fmt::format("GRU({} -> {}{})", in_, hidden_, bidir_ ? ", bidirectional" : "");
}

std::pair<Tensor, Tensor> GRU::run(const Direction& d, bool reverse, const Tensor& gx, const Tensor& h_init,
                                   std::span<const int64_t> lengths, int64_t T) {
  const int64_t B = gx.size(0), H = hidden_;
  const int64_t Tmax = *std::max_element(lengths.begin(), lengths.end());
  std::vector<Tensor> outs(static_cast<size_t>(Tmax));
  Tensor h = h_init;  // (B, H)
  for (int64_t s = 0; s < Tmax; ++s) {
    const int64_t t = reverse ? Tmax - 1 - s : s;
    // Samples with length <= t do not take this step: their state stays (the reverse direction then
    // starts from h_init at t = length - 1) and their output is 0.
    std::vector<float> active(static_cast<size_t>(B));
    bool all = true;
    for (int64_t b = 0; b < B; ++b) {
      active[static_cast<size_t>(b)] = lengths[static_cast<size_t>(b)] > t ? 1.0f : 0.0f;
      all = all && lengths[static_cast<size_t>(b)] > t;
    }
    const Tensor gh = linear(h, d.w_hh, d.b_hh);  // (B, 3H)
    const Tensor gxt = gx.select(1, t);           // (B, 3H)
    const Tensor rz = sigmoid(add(gxt.slice(1, 0, 2 * H), gh.slice(1, 0, 2 * H)));
    const Tensor r = rz.slice(1, 0, H), z = rz.slice(1, H, 2 * H);
    const Tensor n = tanh(add(gxt.slice(1, 2 * H, 3 * H), mul(r, gh.slice(1, 2 * H, 3 * H))));
    const Tensor hn = add(n, mul(z, sub(h, n)));  // (1 - z) n + z h
    if (all) {
      h = hn;
      outs[static_cast<size_t>(t)] = hn;
    } else {
      const Tensor m = Tensor::from_vector({B, 1}, active);
      h = where(m, hn, h);
      outs[static_cast<size_t>(t)] = mul(hn, m);
    }
  }
  Tensor out = stack(outs, 1);  // (B, Tmax, H)
  if (Tmax < T) out = concat({out, Tensor::zeros({B, T - Tmax, H})}, 1);
  return {out, h};
}

GRUOutput GRU::forward(const Tensor& x, std::span<const int64_t> lengths, const Tensor& h0) {
  M23_CHECK(x.defined(), "{}: undefined input", describe());
  M23_CHECK(x.ndim() == 3 && x.size(2) == in_, "{}: input {} must be (B, T, {})", describe(), shape_of(x),
            in_);
  const int64_t B = x.size(0), T = x.size(1), D = num_directions();
  M23_CHECK(B > 0 && T > 0, "{}: empty input {}", describe(), shape_of(x));
  M23_CHECK(static_cast<int64_t>(lengths.size()) == B, "{}: {} lengths for a batch of {} (input {})",
            describe(), lengths.size(), B, shape_of(x));
  for (size_t b = 0; b < lengths.size(); ++b)
    M23_CHECK(lengths[b] >= 1 && lengths[b] <= T, "{}: length {} of sample {} is outside [1, T = {}]",
              describe(), lengths[b], b, T);
  if (h0.defined())
    M23_CHECK(h0.ndim() == 3 && h0.size(0) == D && h0.size(1) == B && h0.size(2) == hidden_,
              "{}: h0 {} must be ({}, {}, {})", describe(), shape_of(h0), D, B, hidden_);
  std::vector<Tensor> outs, finals;
  for (int d = 0; d < D; ++d) {
    const Tensor gx = linear(x, dir_[d].w_ih, dir_[d].b_ih);  // (B, T, 3H), all steps in one GEMM
    const Tensor h_init = h0.defined() ? h0.select(0, d).contiguous() : Tensor::zeros({B, hidden_});
    auto [o, h] = run(dir_[d], d == 1, gx, h_init, lengths, T);
    outs.push_back(o);
    finals.push_back(h);
  }
  GRUOutput r;
  r.output = D == 1 ? outs[0] : concat(outs, 2);
  r.h_n = stack(finals, 0);
  return r;
}

}  // namespace m23::nn
