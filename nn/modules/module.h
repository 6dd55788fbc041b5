#pragma once
// Module: the base of every layer and model. A module owns named parameters (leaf Tensors) and
// named sub-modules; the dotted path of a parameter ("seqTransDecoder.layers.3.mv_attn.in_proj_weight")
// is its checkpoint key and follows the PyTorch module path of the published code, so weights map
// one-to-one. Names are given at registration, in registration order (named_parameters() visits a
// module's own parameters first, then each child in order, as torch's does).
//
// Trainable / frozen: a parameter is trainable iff it requires grad. set_trainable(false) on a module
// freezes its whole subtree (requires_grad false, so backward computes no gradient for it and the
// optimizer skips it); set_trainable(true) unfreezes it. The multi-view stage freezes the model and
// then unfreezes the mv_* sub-modules.
//
// Train / eval: train(true/false) (and eval()) sets the mode of the whole subtree; Dropout reads it.
//
// Ownership: sub-modules are held by shared_ptr; a Module is neither copyable nor movable (its
// parameters alias the members of the derived class). Parameters are Tensors, which alias their
// storage and autograd state when copied: named_parameters() returns such aliases, so writing into
// them (under NoGradGuard) writes into the model. Never reassign a registered member tensor; write
// into it (copy_) instead.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "tensor/tensor.h"

namespace m23::nn {

class Module {
 public:
  // `type` names the module in error messages ("Linear", "LayerNorm", ...).
  explicit Module(std::string type = "Module") : type_(std::move(type)) {}
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;
  Module(Module&&) = delete;
  Module& operator=(Module&&) = delete;

  const std::string& type_name() const { return type_; }

  // ---- registration ----
  // Registers a leaf tensor as parameter `name` and returns it (the same tensor, aliased). The
  // tensor is made to require grad. Throws on an empty name, a name containing '.', a name already
  // used by a parameter or sub-module of this module, an undefined, non-leaf or non-contiguous
  // tensor.
  Tensor register_parameter(const std::string& name, Tensor t);
  // Registers a sub-module and returns it. Same name rules; a null module or one that is already
  // a child of this module (under another name) is refused.
  template <class M>
  std::shared_ptr<M> register_module(const std::string& name, std::shared_ptr<M> m) {
    add_child(name, m);
    return m;
  }

  // ---- traversal (dotted names; this module's own parameters first, then children in order) ----
  std::vector<std::pair<std::string, Tensor>> named_parameters() const;
  std::vector<Tensor> parameters() const;
  // Only those that require grad.
  std::vector<std::pair<std::string, Tensor>> named_trainable_parameters() const;
  std::vector<Tensor> trainable_parameters() const;
  // Every module of the subtree, this one first with the name "" (as torch's named_modules()).
  std::vector<std::pair<std::string, Module*>> named_modules();
  std::vector<std::pair<std::string, const Module*>> named_modules() const;
  // Direct children, in registration order.
  const std::vector<std::pair<std::string, std::shared_ptr<Module>>>& children() const { return children_; }
  // This module's own parameters (not the children's).
  const std::vector<std::pair<std::string, Tensor>>& own_parameters() const { return params_; }

  // Lookup by dotted path ("layers.3.mv_attn"); throws naming the path and the missing part.
  Module& submodule(const std::string& path);
  const Module& submodule(const std::string& path) const;
  Tensor parameter(const std::string& path) const;
  bool has_parameter(const std::string& path) const;

  // Total elements of all (or only the trainable) parameters.
  int64_t num_parameters(bool trainable_only = false) const;

  // ---- modes ----
  // Sets the training mode of this module and every descendant.
  void train(bool on = true);
  void eval() { train(false); }
  bool is_training() const { return training_; }

  // Freezes (false) or unfreezes (true) every parameter of this subtree.
  void set_trainable(bool on);
  // Freezes or unfreezes one parameter by dotted path.
  void set_parameter_trainable(const std::string& path, bool on);
  // True if every parameter of the subtree is trainable (a module without parameters: true).
  bool is_trainable() const;

  // Drops the accumulated gradient of every parameter (torch's zero_grad(set_to_none=True)).
  void zero_grad();

 private:
  const Module* find_submodule(const std::string& path, std::string* missing) const;
  const Tensor* find_parameter(const std::string& path) const;
  void check_new_name(const std::string& name, const char* what) const;
  void add_child(const std::string& name, std::shared_ptr<Module> m);
  void visit_parameters(const std::string& prefix,
                        const std::function<void(const std::string&, const Tensor&)>& f) const;

  std::string type_;
  bool training_ = true;
  std::vector<std::pair<std::string, Tensor>> params_;
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> children_;
};

// A module with a single-tensor forward (the layers that can be chained in a Sequential).
class UnaryModule : public Module {
 public:
  using Module::Module;
  virtual Tensor forward(const Tensor& x) = 0;
  Tensor operator()(const Tensor& x) { return forward(x); }
};

// Children named "0", "1", ... applied in order, like torch.nn.Sequential (so parameter names are
// "time_embed.0.weight", "time_embed.2.bias", ...).
class Sequential : public UnaryModule {
 public:
  Sequential() : UnaryModule("Sequential") {}
  explicit Sequential(std::vector<std::shared_ptr<UnaryModule>> layers);
  // Appends a layer under the name of its index; returns it.
  template <class M>
  std::shared_ptr<M> push_back(std::shared_ptr<M> m) {
    auto r = register_module(std::to_string(layers_.size()), std::move(m));
    layers_.push_back(r);
    return r;
  }
  size_t size() const { return layers_.size(); }
  UnaryModule& operator[](size_t i) const;
  Tensor forward(const Tensor& x) override;

 protected:
  explicit Sequential(std::string type) : UnaryModule(std::move(type)) {}

 private:
  std::vector<std::shared_ptr<UnaryModule>> layers_;
};

}  // namespace m23::nn
