#pragma once
// Optimisation: AdamW with PyTorch's exact update, global-norm gradient clipping, an EMA of the
// weights, and learning-rate schedules.
//
// AdamW (torch.optim.AdamW, amsgrad=False, the single-tensor CPU path of torch 1.13), per parameter
// p with gradient g, at its step t = 1, 2, ... (float32 tensors, scalars in double):
//   p  *= 1 - lr * weight_decay                         (decoupled weight decay)
//   m   = beta1 * m + (1 - beta1) * g                   (exp_avg)
//   v   = beta2 * v + (1 - beta2) * g * g               (exp_avg_sq)
//   p  -= lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps)
// Parameters that are frozen (requires_grad false) or have no gradient are skipped and their step
// does not advance (torch skips parameters whose .grad is None the same way).
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "nn/modules/module.h"
#include "tensor/tensor.h"

namespace m23::nn {

struct AdamWOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 1e-2;
};

// The state of one parameter (torch's optimizer.state[p]): absent until its first step.
struct AdamState {
  int64_t step = 0;
  Tensor exp_avg;     // the parameter's shape
  Tensor exp_avg_sq;  // the parameter's shape
};

class AdamW {
 public:
  // Optimises the given named parameters (all of them; frozen ones are skipped at each step, so a
  // parameter unfrozen later is picked up). Names must be unique: they key the state.
  AdamW(std::vector<std::pair<std::string, Tensor>> params, AdamWOptions options = {});
  // All parameters of the model, by their dotted names.
  explicit AdamW(const Module& model, AdamWOptions options = {});

  // One update of every parameter that requires grad and has a gradient. Runs under NoGradGuard.
  void step();
  // Drops the gradients of all the optimiser's parameters.
  void zero_grad();

  double lr() const { return opt_.lr; }
  void set_lr(double lr);
  const AdamWOptions& options() const { return opt_; }
  const std::vector<std::pair<std::string, Tensor>>& params() const { return params_; }

  // ---- state, for checkpoints ----
  // Per parameter name; parameters that never stepped have no entry.
  const std::map<std::string, AdamState>& state() const { return state_; }
  // Replaces the state (deep copies). Every entry must name a parameter of this optimiser and have
  // the parameter's shapes and step >= 1; otherwise an m23::Error naming the entry.
  void load_state(const std::map<std::string, AdamState>& state);

 private:
  AdamWOptions opt_;
  std::vector<std::pair<std::string, Tensor>> params_;
  std::map<std::string, AdamState> state_;
};

// torch.nn.utils.clip_grad_norm_(params, max_norm) with norm_type 2: the total norm
// N = sqrt(sum over parameters of |g|^2) (parameters without a gradient are skipped); every gradient
// is multiplied by min(1, max_norm / (N + 1e-6)). Returns N (0 when no parameter has a gradient).
double clip_grad_norm_(const std::vector<Tensor>& params, double max_norm);
// The model's trainable parameters.
double clip_grad_norm_(const Module& model, double max_norm);

// Exponential moving average of weights: ema = decay * ema + (1 - decay) * w after each update().
// The shadow copies start as copies of the model's trainable parameters at construction (or of all
// parameters with include_frozen); copy_to() writes them into a model (for sampling with EMA weights).
class EMA {
 public:
  EMA(const Module& model, double decay, bool include_frozen = false);
  void update(const Module& model);
  // One update with this step's decay in place of decay() (e.g. a warm-up, min(decay, (1 + step) /
  // (10 + step)), so that a short run's average is not dominated by the initial weights).
  void update(const Module& model, double decay);
  // Writes the averaged weights into the model's parameters of the same names.
  void copy_to(Module& model) const;
  double decay() const { return decay_; }
  const std::map<std::string, Tensor>& shadow() const { return shadow_; }
  // Replaces the averages (for checkpoints); names and shapes must match the current ones.
  void load_shadow(const std::map<std::string, Tensor>& shadow);

 private:
  double decay_;
  std::map<std::string, Tensor> shadow_;
};

// ---- learning-rate schedules: functions of the step (0-based), returning the learning rate ----

// Linear warm-up to base_lr: base_lr * min(1, (step + 1) / warmup_steps); base_lr if warmup_steps
// is 0.
double warmup_lr(int64_t step, double base_lr, int64_t warmup_steps);
// Linear warm-up for warmup_steps, then cosine decay from base_lr to min_lr over the remaining
// steps up to total_steps:
//   step <  warmup:  base_lr * (step + 1) / warmup
//   step >= warmup:  min_lr + (base_lr - min_lr) * (1 + cos(pi * s)) / 2,
//                    s = min(1, (step - warmup) / (total_steps - warmup))
// (min_lr after total_steps).
double cosine_lr(int64_t step, double base_lr, int64_t warmup_steps, int64_t total_steps,
                 double min_lr = 0.0);

}  // namespace m23::nn
