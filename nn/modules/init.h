#pragma once
// Parameter initialisation as PyTorch does it, so that a freshly built m23 model has the same
// distributions as the published code's (not the same numbers: the RNGs differ).
//   Linear (nn.Linear.reset_parameters): weight (out, in) ~ U(-1/sqrt(in), 1/sqrt(in)) — that is
//     kaiming_uniform_(a = sqrt(5)) — and bias (out) ~ the same bound.
//   MultiheadAttention: in_proj_weight (3D, D) xavier_uniform_, in_proj_bias 0, out_proj.weight as
//     a Linear, out_proj.bias 0.
//   LayerNorm: weight 1, bias 0.
//   Conv1d (nn.Conv1d.reset_parameters): weight (out, in, K) and bias ~ U(-1/sqrt(in*K), 1/sqrt(in*K)).
//   GRU (nn.GRU.reset_parameters): every weight and bias ~ U(-1/sqrt(H), 1/sqrt(H)).
// Every function fills the tensor in place (under NoGradGuard, so a leaf that requires grad can be
// initialised) and draws from `gen`, so a seed fixes the whole model.
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn::init {

// t ~ U[lo, hi).
void uniform_(Tensor& t, float lo, float hi, Generator& gen);
// t (fan_out, fan_in) ~ U(-b, b), b = gain * sqrt(6 / (fan_in + fan_out)).
void xavier_uniform_(Tensor& t, Generator& gen, float gain = 1.0f);
// t (fan_out, fan_in, k...) ~ N(0, std^2), std = gain * sqrt(2 / (fan_in + fan_out)), with the fans
// multiplied by the receptive field (the product of the dims after the first two) as torch's
// xavier_normal_ does for a Conv1d weight (out, in, K).
void xavier_normal_(Tensor& t, Generator& gen, float gain = 1.0f);
// nn.Linear's default: weight (out, in) and bias (out, or undefined) ~ U(-1/sqrt(in), 1/sqrt(in)).
void linear_default_(Tensor& weight, Tensor& bias, Generator& gen);
void zeros_(Tensor& t);
void ones_(Tensor& t);

}  // namespace m23::nn::init
