#include "nn/modules/recurrent.h"

#include <cmath>
#include <string>
#include <vector>

#include "nn/kernels/gru.h"
#include "nn/modules/init.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::nn {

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

GRUOutput GRU::forward(const Tensor& x, std::span<const int64_t> lengths, const Tensor& h0) {
  M23_CHECK(x.defined(), "{}: undefined input", describe());
  M23_CHECK(x.ndim() == 3 && x.size(2) == in_, "{}: input {} must be (B, T, {})", describe(), shape_str(x),
            in_);
  const int64_t B = x.size(0), T = x.size(1), D = num_directions();
  M23_CHECK(B > 0 && T > 0, "{}: empty input {}", describe(), shape_str(x));
  M23_CHECK(static_cast<int64_t>(lengths.size()) == B, "{}: {} lengths for a batch of {} (input {})",
            describe(), lengths.size(), B, shape_str(x));
  for (size_t b = 0; b < lengths.size(); ++b)
    M23_CHECK(lengths[b] >= 1 && lengths[b] <= T, "{}: length {} of sample {} is outside [1, T = {}]",
              describe(), lengths[b], b, T);
  if (h0.defined())
    M23_CHECK(h0.ndim() == 3 && h0.size(0) == D && h0.size(1) == B && h0.size(2) == hidden_,
              "{}: h0 {} must be ({}, {}, {})", describe(), shape_str(h0), D, B, hidden_);
  std::vector<Tensor> outs, finals;
  for (int d = 0; d < D; ++d) {
    const Tensor gx = linear(x, dir_[d].w_ih, dir_[d].b_ih);  // (B, T, 3H), all steps in one GEMM
    const Tensor h_init = h0.defined() ? h0.select(0, d).contiguous() : Tensor::zeros({B, hidden_});
    const Tensor states = detail::gru_direction(gx, h_init, dir_[d].w_hh, dir_[d].b_hh, lengths, d == 1);
    outs.push_back(states.slice(1, 0, T));
    finals.push_back(states.select(1, T));
  }
  GRUOutput r;
  r.output = D == 1 ? outs[0] : concat(outs, 2);
  r.h_n = stack(finals, 0);
  return r;
}

}  // namespace m23::nn
