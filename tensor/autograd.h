#pragma once
// Reverse-mode autodiff. Every differentiable op (or fused kernel) that sees an input requiring
// grad records one Node: a small struct with the op's saved state as named members and a
// backward() beside the forward. The output tensor points at its node, the node at its inputs'
// nodes (or leaf metas); Tensor::backward() orders the reachable nodes topologically and walks
// them in reverse, each node accumulating (+=) into its inputs' gradients.
//
// Memory: a node keeps only what its backward needs (Saved members), never its inputs' data by
// default. After backward the saved state is released unless retain_graph; a second backward over
// the same nodes is then a clear error.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "tensor/tensor.h"

namespace m23 {

// Whether ops record nodes. Thread-local; backward runs with recording off (no double backward).
class GradMode {
 public:
  static bool enabled();
  static void set_enabled(bool on);
};

// Records nothing while alive (sampling, optimizer updates, evaluation).
class NoGradGuard {
 public:
  NoGradGuard() : prev_(GradMode::enabled()) { GradMode::set_enabled(false); }
  ~NoGradGuard() { GradMode::set_enabled(prev_); }
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool prev_;
};

// A tensor kept for backward, with the storage version it had when saved: get() throws if it was
// modified in place since.
class Saved {
 public:
  Saved() = default;
  Saved(const Tensor& t);  // stores t.detach()
  const Tensor& get(const char* node) const;
  bool defined() const { return t_.defined(); }
  void reset() { t_ = Tensor(); }

 private:
  Tensor t_;
  uint64_t version_ = 0;
};

// Where a node sends the gradient of one input: to the input's producer node, or to a leaf's
// .grad, or nowhere (the input does not require grad).
struct Edge {
  std::shared_ptr<Node> fn;
  std::shared_ptr<AutogradMeta> leaf;
  Shape shape;  // the input's shape, to check what backward sends
  bool active() const { return fn || leaf; }
};

class Node {
 public:
  Node() = default;
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;
  // Frees the graph below iteratively: a chain of a million nodes must not overflow the stack.
  virtual ~Node();
  virtual const char* name() const = 0;
  // g = dL/d(output), of the output's shape (any strides). Accumulates into the inputs via
  // accumulate(i, ...), skipping inputs where !needs_grad(i).
  virtual void backward(const Tensor& g) = 0;
  // Frees saved state. Default: nothing saved.
  virtual void release() {}

  bool needs_grad(size_t i) const { return i < inputs.size() && inputs[i].active(); }
  // Adds g (shape must equal input i's shape; any strides) to input i's gradient.
  void accumulate(size_t i, Tensor g);

  // ---- engine bookkeeping ----
  std::vector<Edge> inputs;
  Tensor grad;  // dL/d(output), accumulated by consumers during backward
  bool released = false;
};

// Whether an op with these inputs must record a node (grad mode on and some input requires grad).
bool any_requires_grad(std::initializer_list<const Tensor*> inputs);
bool any_requires_grad(const std::vector<Tensor>& inputs);

// Creates node N wired to `inputs`, or returns null if no input requires grad (or grad mode is
// off). Usage in an op:
//   auto node = make_node<ExpNode>({&x});
//   Tensor y = ...forward...;
//   if (node) { node->y = y; attach(y, node); }
template <class N>
std::shared_ptr<N> make_node(std::initializer_list<const Tensor*> inputs);
template <class N>
std::shared_ptr<N> make_node(const std::vector<Tensor>& inputs);

// Makes `out` the output of `node` (out becomes a non-leaf that requires grad).
void attach(Tensor& out, std::shared_ptr<Node> node);

// Runs backward from `root` (Tensor::backward calls this).
void run_backward(const Tensor& root, const Tensor& seed, bool retain_graph);

// Told, during a backward on this thread, of each leaf whose gradient is complete: the last node
// of the graph that sends it a part has run, so its .grad holds its final value for this backward.
// In the order the leaves complete (deterministic for a given graph). A data-parallel reduction
// starts sending a bucket of gradients here while the rest of the backward runs. One hook per
// thread, set while a GradReadyScope lives.
using GradReadyFn = std::function<void(const AutogradMeta& leaf)>;
class GradReadyScope {
 public:
  explicit GradReadyScope(GradReadyFn fn);
  ~GradReadyScope();
  GradReadyScope(const GradReadyScope&) = delete;
  GradReadyScope& operator=(const GradReadyScope&) = delete;

 private:
  GradReadyFn prev_;
};

// ---------------------------------------------------------------------------------------------
namespace detail {
Edge edge_of(const Tensor& t);
}

template <class N>
std::shared_ptr<N> make_node(std::initializer_list<const Tensor*> inputs) {
  if (!any_requires_grad(inputs)) return nullptr;
  auto n = std::make_shared<N>();
  n->inputs.reserve(inputs.size());
  for (const Tensor* t : inputs) n->inputs.push_back(detail::edge_of(*t));
  return n;
}

template <class N>
std::shared_ptr<N> make_node(const std::vector<Tensor>& inputs) {
  if (!any_requires_grad(inputs)) return nullptr;
  auto n = std::make_shared<N>();
  n->inputs.reserve(inputs.size());
  for (const Tensor& t : inputs) n->inputs.push_back(detail::edge_of(t));
  return n;
}

}  // namespace m23
