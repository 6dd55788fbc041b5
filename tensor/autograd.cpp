#include "tensor/autograd.h"

#include <unordered_map>

#include "tensor/iter.h"
#include "tensor/ops.h"

namespace m23 {

namespace {
thread_local bool g_grad_enabled = true;

// True if nothing else refers to t's buffer and t covers it contiguously: it can then be taken
// over as a gradient buffer and updated in place.
bool exclusively_owned(const Tensor& t) { return t.owns_storage() && t.storage().use_count() == 1; }
}  // namespace

bool GradMode::enabled() { return g_grad_enabled; }
void GradMode::set_enabled(bool on) { g_grad_enabled = on; }

Saved::Saved(const Tensor& t) : t_(t.detach()), version_(t.defined() ? t.storage()->version() : 0) {}

const Tensor& Saved::get(const char* node) const {
  M23_CHECK(t_.defined(),
            "{} backward: a saved tensor was already freed (second backward without retain_graph?)", node);
  M23_CHECK(t_.storage()->version() == version_,
            "{} backward: a tensor saved for backward was modified in place afterwards (version {} -> {})",
            node, version_, t_.storage()->version());
  return t_;
}

namespace detail {
Edge edge_of(const Tensor& t) {
  Edge e;
  if (!t.defined() || !t.meta()) return e;
  e.shape = t.shape();
  if (t.meta()->grad_fn)
    e.fn = t.meta()->grad_fn;
  else if (t.meta()->requires_grad)
    e.leaf = t.meta();
  return e;
}
}  // namespace detail

bool any_requires_grad(std::initializer_list<const Tensor*> inputs) {
  if (!GradMode::enabled()) return false;
  for (const Tensor* t : inputs)
    if (t->defined() && t->requires_grad()) return true;
  return false;
}

bool any_requires_grad(const std::vector<Tensor>& inputs) {
  if (!GradMode::enabled()) return false;
  for (const Tensor& t : inputs)
    if (t.defined() && t.requires_grad()) return true;
  return false;
}

void attach(Tensor& out, std::shared_ptr<Node> node) {
  if (!node) return;
  out.mutable_meta().grad_fn = std::move(node);
}

namespace {
// buf += g, reusing buf's memory when nothing else refers to it.
void accumulate_into(Tensor& buf, Tensor g, bool must_own) {
  if (!buf.defined()) {
    if (!must_own || exclusively_owned(g))
      buf = std::move(g);
    else
      buf = g.clone();
    return;
  }
  if (exclusively_owned(buf)) {
    iter::assign(buf, g, /*accumulate=*/true);
    buf.storage()->bump_version();
  } else {
    buf = add(buf, g);
  }
}
}  // namespace

Node::~Node() {
  std::vector<std::shared_ptr<Node>> orphans;
  auto adopt = [&orphans](Node& n) {
    for (Edge& e : n.inputs)
      if (e.fn && e.fn.use_count() == 1) orphans.push_back(std::move(e.fn));
  };
  adopt(*this);
  while (!orphans.empty()) {
    std::shared_ptr<Node> n = std::move(orphans.back());
    orphans.pop_back();
    adopt(*n);  // n's only-owned inputs move here; n itself then dies with nothing left to free
  }
}

void Node::accumulate(size_t i, Tensor g) {
  if (!needs_grad(i)) return;
  Edge& e = inputs[i];
  M23_CHECK(g.defined(), "{} backward: undefined gradient for input {}", name(), i);
  M23_CHECK(g.shape() == e.shape,
            "{} backward: gradient for input {} has shape {} but the input has shape {}", name(), i,
            g.shape(), e.shape);
  if (e.fn) {
    // Node buffers are only read by their node's backward, so they may alias other tensors.
    accumulate_into(e.fn->grad, std::move(g), /*must_own=*/false);
  } else {
    // A leaf's .grad is the user's (optimizers scale it in place): it must own its memory.
    accumulate_into(e.leaf->grad, std::move(g), /*must_own=*/true);
  }
}

const GradReadyFn& grad_ready_hook();

void run_backward(const Tensor& root, const Tensor& seed_in, bool retain_graph) {
  M23_CHECK(root.defined(), "backward: undefined tensor");
  M23_CHECK(
      root.requires_grad(),
      "backward: tensor of shape {} does not require grad (no input of its graph has requires_grad set, "
      "or it was computed under NoGradGuard)",
      root.shape());
  Tensor seed;
  if (seed_in.defined()) {
    M23_CHECK(seed_in.shape() == root.shape(),
              "backward: seed gradient of shape {} for an output of shape {}", seed_in.shape(), root.shape());
    seed = seed_in.detach();
  } else {
    M23_CHECK(root.numel() == 1,
              "backward: the output has shape {}; a gradient can be created implicitly only for one-element "
              "outputs: pass a seed gradient of that shape",
              root.shape());
    seed = Tensor::ones(root.shape());
  }
  NoGradGuard no_grad;  // backward computations record nothing

  if (!root.grad_fn()) {  // a leaf: its gradient is the seed
    Tensor& g = root.meta()->grad;
    accumulate_into(g, seed, /*must_own=*/true);
    return;
  }

  // Count, for every node reachable from the root, how many reachable nodes consume its output
  // (and, with a grad-ready hook, for every leaf how many reachable nodes send it a part).
  const GradReadyFn& hook = grad_ready_hook();
  std::unordered_map<Node*, int> consumers;
  std::unordered_map<const AutogradMeta*, int> leaf_senders;
  std::vector<Node*> stack{root.grad_fn().get()};
  consumers[root.grad_fn().get()] = 0;
  while (!stack.empty()) {
    Node* n = stack.back();
    stack.pop_back();
    for (Edge& e : n->inputs) {
      if (hook && e.leaf) ++leaf_senders[e.leaf.get()];
      if (!e.fn) continue;
      auto [it, fresh] = consumers.try_emplace(e.fn.get(), 0);
      ++it->second;
      if (fresh) stack.push_back(e.fn.get());
    }
  }

  // Walk in reverse topological order: a node runs once all its consumers have sent their part.
  Node* top = root.grad_fn().get();
  top->grad = Tensor();
  accumulate_into(top->grad, seed, /*must_own=*/false);
  std::vector<Node*> ready{top};
  while (!ready.empty()) {
    Node* n = ready.back();
    ready.pop_back();
    M23_CHECK(!n->released,
              "backward: the graph through node '{}' was already freed by an earlier backward; pass "
              "retain_graph=true to the first backward to run it twice",
              n->name());
    if (n->grad.defined()) {
      Tensor g = std::move(n->grad);
      n->grad = Tensor();
      n->backward(g);
    }
    if (!retain_graph) {
      n->release();
      n->released = true;
    }
    for (Edge& e : n->inputs) {
      if (hook && e.leaf && --leaf_senders[e.leaf.get()] == 0) hook(*e.leaf);
      if (!e.fn) continue;
      if (--consumers[e.fn.get()] == 0) ready.push_back(e.fn.get());
    }
  }
}

namespace {
thread_local GradReadyFn t_grad_ready;
}  // namespace

const GradReadyFn& grad_ready_hook() { return t_grad_ready; }

GradReadyScope::GradReadyScope(GradReadyFn fn) : prev_(std::move(t_grad_ready)) {
  t_grad_ready = std::move(fn);
}
GradReadyScope::~GradReadyScope() { t_grad_ready = std::move(prev_); }

}  // namespace m23
