// nn::Module: dotted parameter names, lookup, registration errors, trainable flags, train/eval,
// zero_grad, Sequential.
#include <doctest/doctest.h>

#include "nn/modules/layers.h"
#include "nn/modules/module.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tests/nn_test_util.h"

using namespace m23;
using namespace m23::nn;
using m23::testing::same_values;

namespace {

// A block with its own parameter registered after its children (named_parameters still lists the
// module's own parameters first, as torch's does).
struct Block : Module {
  std::shared_ptr<Linear> lin;
  std::shared_ptr<LayerNorm> norm;
  std::shared_ptr<Dropout> drop;
  Tensor scale;
  explicit Block(Generator& gen) : Module("Block") {
    lin = register_module("lin", std::make_shared<Linear>(4, 4, gen));
    norm = register_module("norm", std::make_shared<LayerNorm>(4));
    drop = register_module("drop", std::make_shared<Dropout>(0.5f, std::make_shared<Generator>(3)));
    scale = register_parameter("scale", Tensor::ones({4}));
  }
};

struct Toy : Module {
  Tensor bias0;
  std::shared_ptr<Linear> embed;
  std::shared_ptr<Module> layers;
  explicit Toy(Generator& gen) : Module("Toy") {
    embed = register_module("embed", std::make_shared<Linear>(3, 4, gen));
    bias0 = register_parameter("bias0", Tensor::zeros({2}));
    layers = register_module("layers", std::make_shared<Module>("ModuleList"));
    layers->register_module("0", std::make_shared<Block>(gen));
    layers->register_module("1", std::make_shared<Block>(gen));
  }
};

std::vector<std::string> names_of(const std::vector<std::pair<std::string, Tensor>>& v) {
  std::vector<std::string> out;
  for (const auto& [n, t] : v) out.push_back(n);
  return out;
}

}  // namespace

TEST_CASE("Module: dotted parameter names in torch's order, lookup, counts") {
  Generator gen(1);
  Toy m(gen);
  const std::vector<std::string> want{"bias0",
                                      "embed.weight",
                                      "embed.bias",
                                      "layers.0.scale",
                                      "layers.0.lin.weight",
                                      "layers.0.lin.bias",
                                      "layers.0.norm.weight",
                                      "layers.0.norm.bias",
                                      "layers.1.scale",
                                      "layers.1.lin.weight",
                                      "layers.1.lin.bias",
                                      "layers.1.norm.weight",
                                      "layers.1.norm.bias"};
  CHECK(names_of(m.named_parameters()) == want);
  CHECK(m.parameters().size() == want.size());
  CHECK(m.num_parameters() == 2 + 12 + 4 + 2 * (4 + 16 + 4 + 4 + 4));

  std::vector<std::string> mods;
  for (const auto& [n, p] : m.named_modules()) mods.push_back(n);
  CHECK(mods == std::vector<std::string>{"", "embed", "layers", "layers.0", "layers.0.lin", "layers.0.norm",
                                         "layers.0.drop", "layers.1", "layers.1.lin", "layers.1.norm",
                                         "layers.1.drop"});
  CHECK(&m.submodule("layers.1.lin") == m.layers->children()[1].second->children()[0].second.get());
  CHECK(m.submodule("layers.0").type_name() == "Block");

  // parameter() aliases the model's tensor: writes through it are seen by the layer.
  Tensor w = m.parameter("layers.1.lin.weight");
  CHECK(w.shape() == Shape{4, 4});
  {
    NoGradGuard ng;
    w.fill_(0.25f);
  }
  CHECK(static_cast<Block&>(m.submodule("layers.1")).lin->weight().at({2, 3}) == 0.25f);
  CHECK(m.has_parameter("layers.0.norm.bias"));
  CHECK(!m.has_parameter("layers.0.norm.gamma"));
  CHECK(!m.has_parameter("layers.7.norm.bias"));
  CHECK_ERROR(m.parameter("layers.0.lin.gamma"), "layers.0.lin.gamma");
  CHECK_ERROR(m.submodule("layers.2.lin"), "no sub-module 'layers.2'", "layers.2.lin");
  CHECK_ERROR(m.submodule("layers..lin"), "malformed path");
}

TEST_CASE("Module: registration errors") {
  Generator gen(2);
  Module m("Parent");
  m.register_parameter("w", Tensor::zeros({2}));
  auto child = m.register_module("child", std::make_shared<Linear>(2, 2, gen));
  CHECK_ERROR(m.register_parameter("w", Tensor::zeros({2})), "Parent", "'w'", "already exists");
  CHECK_ERROR(m.register_module("w", std::make_shared<Module>()), "'w'", "parameter of that name");
  CHECK_ERROR(m.register_parameter("child", Tensor::zeros({2})), "'child'", "sub-module of that name");
  CHECK_ERROR(m.register_parameter("", Tensor::zeros({2})), "empty name");
  CHECK_ERROR(m.register_module("", std::make_shared<Module>()), "empty name");
  CHECK_ERROR(m.register_parameter("a.b", Tensor::zeros({2})), "'a.b'", "contains '.'");
  CHECK_ERROR(m.register_module("a.b", std::make_shared<Module>()), "'a.b'", "contains '.'");
  CHECK_ERROR(m.register_parameter("u", Tensor()), "'u'", "undefined");
  CHECK_ERROR(m.register_module("n", std::shared_ptr<Module>()), "'n'", "null");
  CHECK_ERROR(m.register_module("again", child), "already registered as 'child'");
  Tensor leaf = Tensor::ones({2});
  leaf.requires_grad_();
  CHECK_ERROR(m.register_parameter("nonleaf", mul(leaf, 2.0f)), "'nonleaf'", "leaf");
  CHECK_ERROR(m.register_parameter("strided", Tensor::zeros({2, 3}).t()), "'strided'", "(3, 2)",
              "contiguous");
  // Nothing of the failed registrations stuck.
  CHECK(names_of(m.named_parameters()) == std::vector<std::string>{"w", "child.weight", "child.bias"});
}

TEST_CASE("Module: trainable flags per parameter and per subtree") {
  Generator gen(3);
  Toy m(gen);
  CHECK(m.is_trainable());
  CHECK(m.named_trainable_parameters().size() == m.named_parameters().size());
  for (const Tensor& p : m.parameters()) CHECK(p.requires_grad());

  // The multi-view recipe: freeze everything, then unfreeze a subtree.
  m.set_trainable(false);
  CHECK(m.named_trainable_parameters().empty());
  CHECK(m.num_parameters(true) == 0);
  m.submodule("layers.1").set_trainable(true);
  CHECK(names_of(m.named_trainable_parameters()) ==
        std::vector<std::string>{"layers.1.scale", "layers.1.lin.weight", "layers.1.lin.bias",
                                 "layers.1.norm.weight", "layers.1.norm.bias"});
  CHECK(m.num_parameters(true) == 32);
  CHECK(!m.is_trainable());
  CHECK(m.submodule("layers.1").is_trainable());
  CHECK(!m.parameter("embed.weight").requires_grad());
  m.set_parameter_trainable("layers.1.norm.bias", false);
  CHECK(!m.parameter("layers.1.norm.bias").requires_grad());
  CHECK(m.trainable_parameters().size() == 4);

  // Backward gives gradients only to trainable parameters.
  m.eval();
  Generator g2(4);
  const Tensor x = randn({5, 3}, g2);
  Block& b1 = static_cast<Block&>(m.submodule("layers.1"));
  Block& b0 = static_cast<Block&>(m.submodule("layers.0"));
  Tensor h = b0.norm->forward(b0.lin->forward(m.embed->forward(x))) * b0.scale;
  h = b1.norm->forward(b1.lin->forward(h)) * b1.scale;
  sum(h * h).backward();
  for (const auto& [n, p] : m.named_parameters()) {
    INFO(n);
    CHECK(p.grad().defined() == p.requires_grad());
  }
  // Freezing drops a stale gradient, so an optimizer cannot apply it.
  b1.lin->set_trainable(false);
  CHECK(!b1.lin->weight().grad().defined());
  m.zero_grad();
  for (const Tensor& p : m.parameters()) CHECK(!p.grad().defined());
}

TEST_CASE("Module: train / eval propagate to the whole subtree") {
  Generator gen(5);
  Toy m(gen);
  for (const auto& [n, mod] : m.named_modules()) CHECK(mod->is_training());
  m.eval();
  for (const auto& [n, mod] : m.named_modules()) CHECK(!mod->is_training());
  // A module registered into an eval-mode parent takes the parent's mode.
  auto late = m.layers->register_module("2", std::make_shared<Block>(gen));
  CHECK(!late->drop->is_training());
  m.submodule("layers.0").train();
  CHECK(m.submodule("layers.0.drop").is_training());
  CHECK(!m.submodule("layers.1.drop").is_training());
  CHECK(!m.is_training());
  m.train();
  for (const auto& [n, mod] : m.named_modules()) CHECK(mod->is_training());

  // Dropout obeys the mode: identity in eval, a mask in training.
  const Tensor x = Tensor::ones({1000});
  Dropout& d = *late->drop;
  d.eval();
  CHECK(same_values(d.forward(x), x));
  d.train();
  const auto y = d.forward(x).to_vector();
  int zeros = 0;
  for (float v : y) {
    CHECK((v == 0.0f || v == 2.0f));
    zeros += v == 0.0f;
  }
  CHECK(zeros > 400);
  CHECK(zeros < 600);
}

TEST_CASE("Sequential: children named by index, applied in order") {
  Generator gen(6);
  Sequential s;
  auto a = s.push_back(std::make_shared<Linear>(3, 5, gen));
  s.push_back(std::make_shared<SiLU>());
  auto c = s.push_back(std::make_shared<Linear>(5, 2, gen, /*bias=*/false));
  CHECK(s.size() == 3);
  CHECK(names_of(s.named_parameters()) == std::vector<std::string>{"0.weight", "0.bias", "2.weight"});
  CHECK(&s[2] == c.get());
  CHECK_ERROR(s[3], "index 3");
  Generator g2(7);
  const Tensor x = randn({4, 3}, g2);
  const Tensor want = linear(silu(linear(x, a->weight(), a->bias())), c->weight());
  CHECK(same_values(s.forward(x), want));
}
