#include "nn/modules/module.h"

#include "tensor/error.h"

namespace m23::nn {

namespace {

// "a" + "b" -> "a.b"; either side may be empty (the root's name is "").
std::string join(const std::string& prefix, const std::string& name) {
  if (prefix.empty()) return name;
  return name.empty() ? prefix : prefix + "." + name;
}

// Splits "a.b.c" into {"a", "b", "c"}; throws on an empty path or an empty part.
std::vector<std::string> split_path(const std::string& path, const std::string& type) {
  M23_CHECK(!path.empty(), "{}: empty module/parameter path", type);
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    const size_t dot = path.find('.', start);
    const std::string part = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    M23_CHECK(!part.empty(), "{}: malformed path '{}' (empty component)", type, path);
    parts.push_back(part);
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  return parts;
}

}  // namespace

void Module::check_new_name(const std::string& name, const char* what) const {
  M23_CHECK(!name.empty(), "{}: cannot register a {} with an empty name", type_, what);
  M23_CHECK(name.find('.') == std::string::npos,
            "{}: {} name '{}' contains '.' (dots separate the levels of a path; register a sub-module "
            "instead)",
            type_, what, name);
  for (const auto& [n, t] : params_)
    M23_CHECK(n != name, "{}: cannot register {} '{}': a parameter of that name already exists", type_, what,
              name);
  for (const auto& [n, m] : children_)
    M23_CHECK(n != name, "{}: cannot register {} '{}': a sub-module of that name already exists", type_, what,
              name);
}

Tensor Module::register_parameter(const std::string& name, Tensor t) {
  check_new_name(name, "parameter");
  M23_CHECK(t.defined(), "{}: parameter '{}' is an undefined tensor", type_, name);
  M23_CHECK(t.is_leaf(), "{}: parameter '{}' must be a leaf tensor (detach() it first)", type_, name);
  // The optimizers update parameters in place with flat loops.
  M23_CHECK(t.is_contiguous(), "{}: parameter '{}' of shape {} must be contiguous (clone() it)", type_, name,
            t.shape());
  // Creates the autograd meta now, so that every alias handed out later shares it.
  t.requires_grad_(true);
  params_.emplace_back(name, t);
  return t;
}

void Module::add_child(const std::string& name, std::shared_ptr<Module> m) {
  check_new_name(name, "sub-module");
  M23_CHECK(m != nullptr, "{}: sub-module '{}' is null", type_, name);
  M23_CHECK(m.get() != this, "{}: cannot register a module as its own child ('{}')", type_, name);
  for (const auto& [n, c] : children_)
    M23_CHECK(c != m, "{}: sub-module '{}' is already registered as '{}'", type_, name, n);
  m->train(training_);
  children_.emplace_back(name, std::move(m));
}

void Module::visit_parameters(const std::string& prefix,
                              const std::function<void(const std::string&, const Tensor&)>& f) const {
  for (const auto& [n, t] : params_) f(join(prefix, n), t);
  for (const auto& [n, c] : children_) c->visit_parameters(join(prefix, n), f);
}

std::vector<std::pair<std::string, Tensor>> Module::named_parameters() const {
  std::vector<std::pair<std::string, Tensor>> out;
  visit_parameters("", [&](const std::string& n, const Tensor& t) { out.emplace_back(n, t); });
  return out;
}

std::vector<Tensor> Module::parameters() const {
  std::vector<Tensor> out;
  visit_parameters("", [&](const std::string&, const Tensor& t) { out.push_back(t); });
  return out;
}

std::vector<std::pair<std::string, Tensor>> Module::named_trainable_parameters() const {
  std::vector<std::pair<std::string, Tensor>> out;
  visit_parameters("", [&](const std::string& n, const Tensor& t) {
    if (t.requires_grad()) out.emplace_back(n, t);
  });
  return out;
}

std::vector<Tensor> Module::trainable_parameters() const {
  std::vector<Tensor> out;
  visit_parameters("", [&](const std::string&, const Tensor& t) {
    if (t.requires_grad()) out.push_back(t);
  });
  return out;
}

std::vector<std::pair<std::string, Module*>> Module::named_modules() {
  std::vector<std::pair<std::string, Module*>> out{{"", this}};
  for (const auto& [n, c] : children_)
    for (auto& [sub, m] : c->named_modules()) out.emplace_back(join(n, sub), m);
  return out;
}

std::vector<std::pair<std::string, const Module*>> Module::named_modules() const {
  std::vector<std::pair<std::string, const Module*>> out{{"", this}};
  for (const auto& [n, c] : children_)
    for (auto& [sub, m] : std::as_const(*c).named_modules()) out.emplace_back(join(n, sub), m);
  return out;
}

const Module* Module::find_submodule(const std::string& path, std::string* missing) const {
  const Module* m = this;
  std::string walked;
  for (const std::string& part : split_path(path, type_)) {
    const Module* next = nullptr;
    for (const auto& [n, c] : m->children_)
      if (n == part) next = c.get();
    walked = join(walked, part);
    if (next == nullptr) {
      if (missing) *missing = walked;
      return nullptr;
    }
    m = next;
  }
  return m;
}

const Module& Module::submodule(const std::string& path) const {
  std::string missing;
  const Module* m = find_submodule(path, &missing);
  M23_CHECK(m != nullptr, "{}: no sub-module '{}' (looking up '{}')", type_, missing, path);
  return *m;
}

Module& Module::submodule(const std::string& path) {
  return const_cast<Module&>(std::as_const(*this).submodule(path));
}

const Tensor* Module::find_parameter(const std::string& path) const {
  const size_t dot = path.rfind('.');
  const Module* owner = dot == std::string::npos ? this : find_submodule(path.substr(0, dot), nullptr);
  if (owner == nullptr) return nullptr;
  const std::string leaf = dot == std::string::npos ? path : path.substr(dot + 1);
  for (const auto& [n, t] : owner->params_)
    if (n == leaf) return &t;
  return nullptr;
}

bool Module::has_parameter(const std::string& path) const { return find_parameter(path) != nullptr; }

Tensor Module::parameter(const std::string& path) const {
  const Tensor* t = find_parameter(path);
  M23_CHECK(t != nullptr, "{}: no parameter '{}'", type_, path);
  return *t;
}

int64_t Module::num_parameters(bool trainable_only) const {
  int64_t n = 0;
  visit_parameters("", [&](const std::string&, const Tensor& t) {
    if (!trainable_only || t.requires_grad()) n += t.numel();
  });
  return n;
}

void Module::train(bool on) {
  training_ = on;
  for (auto& [n, c] : children_) c->train(on);
}

void Module::set_trainable(bool on) {
  for (auto& [n, t] : params_) {
    t.requires_grad_(on);
    // A frozen parameter keeps no stale gradient (the optimizer must not apply it).
    if (!on) t.zero_grad();
  }
  for (auto& [n, c] : children_) c->set_trainable(on);
}

void Module::set_parameter_trainable(const std::string& path, bool on) {
  Tensor t = parameter(path);
  t.requires_grad_(on);
  if (!on) t.zero_grad();
}

bool Module::is_trainable() const {
  bool all = true;
  visit_parameters("", [&](const std::string&, const Tensor& t) { all = all && t.requires_grad(); });
  return all;
}

void Module::zero_grad() {
  visit_parameters("", [](const std::string&, const Tensor& t) {
    Tensor alias = t;
    alias.zero_grad();
  });
}

// ---- Sequential ----

Sequential::Sequential(std::vector<std::shared_ptr<UnaryModule>> layers) : UnaryModule("Sequential") {
  for (auto& m : layers) push_back(std::move(m));
}

UnaryModule& Sequential::operator[](size_t i) const {
  M23_CHECK(i < layers_.size(), "Sequential: index {} out of range (size {})", i, layers_.size());
  return *layers_[i];
}

Tensor Sequential::forward(const Tensor& x) {
  Tensor h = x;
  for (auto& m : layers_) h = m->forward(h);
  return h;
}

}  // namespace m23::nn
