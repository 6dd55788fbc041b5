// CLIP's text transformer (nn/models/clip_text.h) against PyTorch: a model of the published
// architecture with random weights (tests/fixtures/clip/gen_clip_text_fixtures.py) in OpenAI's key
// layout (a state dict and a TorchScript archive) and Hugging Face's, every block's output, the
// final hidden state and the pooled feature within 1e-5; bad weights give errors naming them.
#include <doctest/doctest.h>

#include "nn/models/clip_text.h"
#include "tensor/io_safetensors.h"
#include "tests/fixture.h"
#include "tests/test_util.h"

namespace {

namespace fs = std::filesystem;
using m23::nn::ClipTextModel;

fs::path clip_file(const std::string& name) { return fs::path(M23_FIXTURES_DIR) / "clip" / name; }

void check_model(const ClipTextModel& m) {
  const m23::testing::Fixture fx("clip", "text");
  const std::vector<int64_t> ids = fx.ints("ids");
  const ClipTextModel::Output out = m.forward(ids, 3, true);
  REQUIRE(out.blocks.size() == 2);
  for (size_t l = 0; l < out.blocks.size(); ++l) {
    INFO("block ", l);
    CHECK(m23::testing::max_abs_diff(out.blocks[l], fx("layer" + std::to_string(l))) < 1e-5);
  }
  CHECK(m23::testing::max_abs_diff(out.hidden, fx("hidden")) < 1e-5);
  REQUIRE(out.pooled.defined());
  CHECK(m23::testing::max_abs_diff(out.pooled, fx("pooled")) < 1e-5);
}

}  // namespace

TEST_CASE(
    "ClipTextModel: OpenAI's state dict, its TorchScript archive and Hugging Face's layout equal PyTorch") {
  std::string layout;
  const auto a = ClipTextModel::load(clip_file("openai.pt"), 2, &layout);
  CHECK(layout == "openai");
  const m23::nn::ClipTextConfig& c = a->config();
  CHECK(c.vocab == 200);
  CHECK(c.context == 16);
  CHECK(c.width == 16);
  CHECK(c.layers == 2);
  CHECK(c.embed_dim == 12);
  check_model(*a);
  const auto s = ClipTextModel::load(clip_file("openai_script.pt"), 2, &layout);
  CHECK(layout == "openai");
  check_model(*s);
  const auto h = ClipTextModel::load(clip_file("hf.safetensors"), 2, &layout);
  CHECK(layout == "huggingface");
  check_model(*h);
  // The parameters are frozen and carry OpenAI's names.
  CHECK(a->num_parameters(true) == 0);
  CHECK(a->has_parameter("transformer.resblocks.1.mlp.c_proj.weight"));
}

TEST_CASE("ClipTextModel: a later token never changes an earlier one (causal), and bad input is refused") {
  const auto m = ClipTextModel::load(clip_file("openai.pt"), 2);
  std::vector<int64_t> a(16, 0), b(16, 0);
  a[0] = b[0] = 198;
  a[1] = b[1] = 17;
  a[2] = b[2] = 199;
  b[3] = 42;  // after end-of-text: padding that differs
  const auto oa = m->forward(a, 1), ob = m->forward(b, 1);
  CHECK(m23::testing::max_abs_diff(oa.hidden.slice(1, 0, 3), ob.hidden.slice(1, 0, 3)) == 0);
  CHECK(m23::testing::max_abs_diff(oa.pooled, ob.pooled) == 0);
  CHECK_ERROR(m->forward(std::vector<int64_t>(15, 0), 1), "15 ids for 1 rows of context 16");
  CHECK_ERROR(m->forward(std::vector<int64_t>(16, 200), 1), "id 200 outside the vocabulary of 200");

  // A state dict without the text tower, one with a misshapen weight, one too narrow for W/64 heads.
  std::map<std::string, m23::Tensor> sd = m23::load_safetensors(clip_file("hf.safetensors"));
  CHECK_ERROR(ClipTextModel::from_state_dict({{"visual.x", m23::Tensor::zeros({2})}}, "x.pt"), "x.pt",
              "neither OpenAI's names");
  CHECK_ERROR(ClipTextModel::from_state_dict(sd, "hf.safetensors"), "width 16 is below 64");
  sd["text_model.encoder.layers.1.mlp.fc2.bias"] = m23::Tensor::zeros({17});
  CHECK_ERROR(ClipTextModel::from_state_dict(sd, "hf.safetensors", 2), "hf.safetensors",
              "'transformer.resblocks.1.mlp.c_proj.bias' is (17), the model needs (16)");
  sd.erase("text_model.encoder.layers.0.self_attn.k_proj.weight");
  CHECK_ERROR(ClipTextModel::from_state_dict(sd, "hf.safetensors", 2), "no weight",
              "text_model.encoder.layers.0.self_attn.k_proj.weight");
}
