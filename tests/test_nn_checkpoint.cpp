// Checkpoints: round trip (model, AdamW state, EMA, metadata), strict-mode errors, partial
// loading (a multi-view model from a 2D one), damaged files, atomic writes.
#include <doctest/doctest.h>
#include <sys/resource.h>

#include <csignal>
#include <cstring>
#include <limits>

#include "nn/modules/checkpoint.h"
#include "nn/modules/layers.h"
#include "tensor/autograd.h"
#include "tensor/io_safetensors.h"
#include "tensor/ops.h"
#include "tests/nn_test_util.h"
#include "tests/test_io_util.h"

using namespace m23;
using namespace m23::nn;
using m23::testing::same_values;

namespace {

// The shape of the real models in miniature: "input_process.poseEmbedding", "seqTransDecoder.layers.N.*",
// and with multiview the extra mv_* parameters of each layer.
struct ToyLayer : Module {
  ToyLayer(Generator& gen, bool multiview, int64_t d) : Module("ToyLayer") {
    if (multiview) {
      register_module("mv_norm", std::make_shared<LayerNorm>(d));
      register_module("mv_linear", std::make_shared<Linear>(d, d, gen));
    }
    register_module("linear1", std::make_shared<Linear>(d, 2 * d, gen));
    register_module("norm1", std::make_shared<LayerNorm>(d));
  }
};

struct ToyModel : Module {
  ToyModel(uint64_t seed, bool multiview, int64_t d = 4) : Module("ToyModel") {
    Generator gen(seed);
    auto ip = register_module("input_process", std::make_shared<Module>("_Proc"));
    ip->register_module("poseEmbedding", std::make_shared<Linear>(3, d, gen));
    auto dec = register_module("seqTransDecoder", std::make_shared<Module>());
    auto layers = dec->register_module("layers", std::make_shared<Module>("ModuleList"));
    for (int i = 0; i < 2; ++i)
      layers->register_module(std::to_string(i), std::make_shared<ToyLayer>(gen, multiview, d));
    // Give the LayerNorms non-default values, so that a load visibly changes them.
    NoGradGuard ng;
    for (Tensor p : parameters()) p.add_(uniform(p.shape(), -0.1f, 0.1f, gen));
  }
};

std::map<std::string, std::vector<float>> values_of(const Module& m) {
  std::map<std::string, std::vector<float>> out;
  for (const auto& [n, p] : m.named_parameters()) out[n] = p.to_vector();
  return out;
}

// One AdamW step on a quadratic loss, so that the optimizer has state.
void train_step(ToyModel& m, AdamW& opt) {
  m.zero_grad();
  Tensor loss = Tensor::scalar(0.0f);
  for (const Tensor& p : m.trainable_parameters()) loss = add(loss, sum(mul(p, p)));
  loss.backward();
  opt.step();
}

}  // namespace

TEST_CASE("checkpoint: round trip of model, AdamW state, EMA and metadata") {
  TempDir dir;
  const auto path = dir / "ckpt.safetensors";
  ToyModel a(1, true);
  AdamW opt(a, AdamWOptions{.lr = 0.01});
  train_step(a, opt);
  train_step(a, opt);
  EMA ema(a, 0.99);
  train_step(a, opt);
  ema.update(a);
  save_checkpoint(path, a, CheckpointInfo{1234, R"({"layers": 2, "dim": 4})", {{"run", "unit-test"}}},
                  {.optim = &opt, .ema = &ema});

  // The file is plain safetensors keyed by parameter names.
  std::map<std::string, std::string> meta;
  const auto raw = load_safetensors(path, &meta);
  CHECK(raw.contains("seqTransDecoder.layers.1.mv_linear.weight"));
  CHECK(raw.contains("optim.exp_avg.input_process.poseEmbedding.weight"));
  CHECK(raw.contains("optim.exp_avg_sq.seqTransDecoder.layers.0.norm1.bias"));
  CHECK(raw.contains("ema.seqTransDecoder.layers.0.linear1.bias"));
  CHECK(meta.at("step") == "1234");
  CHECK(meta.at("optim.step.seqTransDecoder.layers.0.norm1.bias") == "3");

  const CheckpointInfo only = read_checkpoint_info(path);
  CHECK(only.step == 1234);
  CHECK(only.config == R"({"layers": 2, "dim": 4})");
  CHECK(only.extra == std::map<std::string, std::string>{{"run", "unit-test"}});

  ToyModel b(2, true);
  CHECK(values_of(a) != values_of(b));
  AdamW opt_b(b, AdamWOptions{.lr = 0.01});
  EMA ema_b(b, 0.99);
  const CheckpointInfo info = load_checkpoint(path, b, {.optim = &opt_b, .ema = &ema_b});
  CHECK(info.step == 1234);
  CHECK(info.extra.at("run") == "unit-test");
  CHECK(values_of(a) == values_of(b));
  REQUIRE(opt_b.state().size() == opt.state().size());
  for (const auto& [n, s] : opt.state()) {
    CHECK(opt_b.state().at(n).step == 3);
    CHECK(same_values(opt_b.state().at(n).exp_avg, s.exp_avg));
    CHECK(same_values(opt_b.state().at(n).exp_avg_sq, s.exp_avg_sq));
  }
  for (const auto& [n, e] : ema.shadow()) CHECK(same_values(ema_b.shadow().at(n), e));
  // Both continue identically.
  train_step(a, opt);
  train_step(b, opt_b);
  CHECK(values_of(a) == values_of(b));

  // Generator states (the dropout stream) are restored too.
  Generator drop(0xfedcba9876543210ull);
  drop.reserve(1001);
  save_checkpoint(dir / "rng.safetensors", a, {}, {.generators = {{"dropout", &drop}}});
  Generator other(1);
  load_checkpoint(dir / "rng.safetensors", b, {.generators = {{"dropout", &other}}});
  CHECK(other.seed() == 0xfedcba9876543210ull);
  CHECK(other.offset() == drop.offset());
  CHECK_ERROR(load_checkpoint(path, b, {.generators = {{"dropout", &other}}}), "ckpt.safetensors",
              "no state for generator 'dropout'");

  // A model-only checkpoint loads into a model, but not into a model + optimizer.
  save_checkpoint(dir / "model_only.safetensors", a, {});
  load_checkpoint(dir / "model_only.safetensors", b);
  CHECK_ERROR(load_checkpoint(dir / "model_only.safetensors", b, {.optim = &opt_b}), "model_only.safetensors",
              "no optimizer state");
  CHECK_ERROR(load_checkpoint(dir / "model_only.safetensors", b, {.ema = &ema_b}), "no EMA weights");
  CHECK_ERROR(save_checkpoint(dir / "x.safetensors", a, CheckpointInfo{0, "", {{"step", "1"}}}), "'step'",
              "reserved");
}

TEST_CASE("checkpoint: strict loading names the key and the file, and changes nothing on failure") {
  TempDir dir;
  const auto path2d = dir / "m2d.safetensors", pathmv = dir / "mmv.safetensors";
  save_checkpoint(path2d, ToyModel(1, false), {});
  save_checkpoint(pathmv, ToyModel(1, true), {});

  SUBCASE("missing keys") {
    ToyModel mv(3, true);
    const auto before = values_of(mv);
    CHECK_ERROR(load_checkpoint(path2d, mv), "m2d.safetensors", "missing keys",
                "seqTransDecoder.layers.0.mv_norm.weight");
    CHECK(values_of(mv) == before);
  }
  SUBCASE("unexpected keys") {
    ToyModel m2(3, false);
    const auto before = values_of(m2);
    CHECK_ERROR(load_checkpoint(pathmv, m2), "mmv.safetensors", "unexpected keys",
                "seqTransDecoder.layers.0.mv_linear.bias");
    CHECK(values_of(m2) == before);
  }
  SUBCASE("shape mismatch") {
    ToyModel wide(3, false, 6);
    const auto before = values_of(wide);
    CHECK_ERROR(load_checkpoint(path2d, wide), "m2d.safetensors", "'input_process.poseEmbedding.weight'",
                "(4, 3) in the file but (6, 3) in the model");
    CHECK(values_of(wide) == before);
  }
  SUBCASE("optimizer state for another model") {
    ToyModel mv(3, true);
    AdamW opt(mv);
    train_step(mv, opt);
    save_checkpoint(dir / "with_optim.safetensors", mv, {}, {.optim = &opt});
    ToyModel other(4, true);
    AdamW opt_other(other.named_parameters().front().second.defined()
                        ? std::vector<std::pair<std::string, Tensor>>{other.named_parameters().front()}
                        : std::vector<std::pair<std::string, Tensor>>{});
    const auto before = values_of(other);
    CHECK_ERROR(load_checkpoint(dir / "with_optim.safetensors", other, {.optim = &opt_other}),
                "with_optim.safetensors", "not a parameter of this optimizer");
    CHECK(values_of(other) == before);
    CHECK(opt_other.state().empty());
  }
  SUBCASE("a tensor relabelled to another dtype of the same size") {
    std::string bytes = m23::testing::slurp(path2d);
    const size_t at = bytes.find("\"F32\"");
    REQUIRE(at != std::string::npos);
    bytes.replace(at, 5, "\"I32\"");
    write_text_atomic(dir / "i32.safetensors", bytes, "test");
    ToyModel m2(3, false);
    const auto before = values_of(m2);
    CHECK_ERROR(load_checkpoint(dir / "i32.safetensors", m2), "i32.safetensors", "is I32 in the file",
                "m23 checkpoints hold F32 only");
    CHECK(values_of(m2) == before);
  }
  SUBCASE("a NaN in the EMA, the optimizer state or a weight") {
    ToyModel mv(3, true);
    AdamW opt(mv);
    train_step(mv, opt);
    EMA ema(mv, 0.99);
    save_checkpoint(dir / "full.safetensors", mv, {}, {.optim = &opt, .ema = &ema});
    for (const std::string prefix : {"ema.", "optim.exp_avg_sq.", ""}) {
      SafeTensorsFile f = read_safetensors(dir / "full.safetensors");
      std::string name;
      for (auto& [n, a] : f.tensors)
        if (prefix.empty() ? n.rfind("ema.", 0) != 0 && n.rfind("optim.", 0) != 0 : n.rfind(prefix, 0) == 0) {
          const float nan = std::numeric_limits<float>::quiet_NaN();
          std::memcpy(a.bytes.data() + 4, &nan, 4);
          name = n;
          break;
        }
      REQUIRE(!name.empty());
      write_safetensors(dir / "nan.safetensors", f);
      ToyModel m(3, true);
      AdamW o(m);
      EMA e(m, 0.99);
      const auto before = values_of(m);
      CAPTURE(name);
      CHECK_ERROR(load_checkpoint(dir / "nan.safetensors", m, {.optim = &o, .ema = &e}), "nan.safetensors",
                  "tensor '" + name + "' has a non-finite value (nan) at element 1");
      CHECK(values_of(m) == before);
    }
  }
  SUBCASE("a negative step") {
    SafeTensorsFile f = read_safetensors(path2d);
    f.metadata["step"] = "-5";
    write_safetensors(dir / "neg.safetensors", f);
    ToyModel m2(3, false);
    CHECK_ERROR(load_checkpoint(dir / "neg.safetensors", m2), "neg.safetensors", "'step' = -5 must be >= 0");
  }
  SUBCASE("not a checkpoint") {
    save_safetensors(dir / "plain.safetensors", {{"w", Tensor::zeros({2})}});
    ToyModel m2(3, false);
    CHECK_ERROR(load_checkpoint(dir / "plain.safetensors", m2), "plain.safetensors", "not an m23 checkpoint");
  }
}

TEST_CASE("checkpoint: partial load initialises a multi-view model from a 2D one") {
  TempDir dir;
  const auto path2d = dir / "m2d.safetensors";
  const ToyModel m2d(1, false);
  save_checkpoint(path2d, m2d, CheckpointInfo{77, "{}", {}});
  ToyModel mv(2, true);
  const auto before = values_of(mv);

  const PartialLoadReport rep = load_checkpoint_partial(path2d, mv);
  CHECK(rep.info.step == 77);
  CHECK(rep.loaded.size() == m2d.named_parameters().size());
  CHECK(rep.unexpected.empty());
  CHECK(rep.missing ==
        std::vector<std::string>{
            "seqTransDecoder.layers.0.mv_norm.weight", "seqTransDecoder.layers.0.mv_norm.bias",
            "seqTransDecoder.layers.0.mv_linear.weight", "seqTransDecoder.layers.0.mv_linear.bias",
            "seqTransDecoder.layers.1.mv_norm.weight", "seqTransDecoder.layers.1.mv_norm.bias",
            "seqTransDecoder.layers.1.mv_linear.weight", "seqTransDecoder.layers.1.mv_linear.bias"});
  const auto after = values_of(mv), src = values_of(m2d);
  for (const auto& [n, v] : after) {
    INFO(n);
    if (src.contains(n))
      CHECK(v == src.at(n));
    else
      CHECK(v == before.at(n));  // mv_* stay at their initialisation
  }

  // The other way round: the file's mv_* keys are unexpected: an error unless ignored.
  const auto pathmv = dir / "mmv.safetensors";
  save_checkpoint(pathmv, mv, {});
  ToyModel back(3, false);
  const auto back_before = values_of(back);
  CHECK_ERROR(load_checkpoint_partial(pathmv, back), "mmv.safetensors", "unexpected keys",
              "seqTransDecoder.layers.0.mv_norm.weight", "ignore_unexpected");
  CHECK(values_of(back) == back_before);
  const auto rep2 = load_checkpoint_partial(pathmv, back, PartialLoadOptions{.ignore_unexpected = true});
  CHECK(rep2.unexpected.size() == 8);
  CHECK(rep2.missing.empty());
  CHECK(values_of(back) == src);

  // A foreign safetensors file (a converted PyTorch state dict: no m23 metadata) loads only when
  // allowed; its extra keys (a persistent buffer here) are reported.
  std::map<std::string, Tensor> sd;
  for (const auto& [n, p] : m2d.named_parameters()) sd[n] = p.detach();
  sd["sequence_pos_encoder.pe"] = Tensor::zeros({5, 4});
  save_safetensors(dir / "torch.safetensors", sd, {{"source", "torch"}});
  ToyModel fresh(4, true);
  CHECK_ERROR(load_checkpoint_partial(dir / "torch.safetensors", fresh), "torch.safetensors",
              "not an m23 checkpoint");
  const auto rep3 = load_checkpoint_partial(
      dir / "torch.safetensors", fresh, PartialLoadOptions{.ignore_unexpected = true, .allow_foreign = true});
  CHECK(rep3.unexpected == std::vector<std::string>{"sequence_pos_encoder.pe"});
  CHECK(rep3.loaded.size() == m2d.named_parameters().size());
  CHECK(rep3.info.step == 0);
  CHECK(rep3.info.extra.at("source") == "torch");
  CHECK(values_of(fresh).at("input_process.poseEmbedding.weight") ==
        src.at("input_process.poseEmbedding.weight"));

  // Shape mismatches are errors in partial mode too.
  ToyModel wide(3, true, 6);
  CHECK_ERROR(load_checkpoint_partial(path2d, wide), "m2d.safetensors", "input_process.poseEmbedding.weight",
              "(4, 3) in the file but (6, 3) in the model");
}

TEST_CASE("checkpoint: truncated and corrupted files are clear errors") {
  TempDir dir;
  const auto path = dir / "c.safetensors";
  save_checkpoint(path, ToyModel(1, true), {});
  const std::string bytes = slurp(path);
  ToyModel m(2, true);
  const auto before = values_of(m);
  write_raw(path, bytes.substr(0, bytes.size() / 2));
  CHECK_ERROR(load_checkpoint(path, m), "c.safetensors");
  write_raw(path, bytes.substr(0, 5));
  CHECK_ERROR(load_checkpoint(path, m), "c.safetensors");
  std::string flipped = bytes;
  flipped[10] = '\x01';  // inside the JSON header
  write_raw(path, flipped);
  CHECK_ERROR(load_checkpoint(path, m), "c.safetensors");
  CHECK_ERROR(load_checkpoint(dir / "absent.safetensors", m), "absent.safetensors");
  CHECK(values_of(m) == before);
}

TEST_CASE("checkpoint: a failed save leaves the existing file untouched") {
  TempDir dir;
  const auto path = dir / "ckpt.safetensors";
  save_checkpoint(path, ToyModel(1, false), CheckpointInfo{1, "", {}});
  const std::string before = slurp(path);
  ToyModel big(2, false, 48);  // ~20 KB of parameters
  struct rlimit old {};
  REQUIRE(getrlimit(RLIMIT_FSIZE, &old) == 0);
  struct rlimit lim = old;
  lim.rlim_cur = 4096;
  auto* old_handler = std::signal(SIGXFSZ, SIG_IGN);
  REQUIRE(setrlimit(RLIMIT_FSIZE, &lim) == 0);
  const std::string msg = error_of([&] { save_checkpoint(path, big, CheckpointInfo{2, "", {}}); });
  setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, old_handler);
  INFO(msg);
  CHECK(msg.find("ckpt.safetensors") != std::string::npos);
  CHECK(msg.find("write failed") != std::string::npos);
  CHECK(slurp(path) == before);
  CHECK(dir.files() == std::vector<std::string>{"ckpt.safetensors"});
  CHECK(read_checkpoint_info(path).step == 1);

  // Reserved prefixes cannot be parameter names.
  Module bad("Bad");
  bad.register_module("optim", std::make_shared<LayerNorm>(2));
  CHECK_ERROR(save_checkpoint(dir / "bad.safetensors", bad, {}), "'optim.weight'", "reserved");
}
