// The released Motion-2-to-3 model read and sampled without Python (issue 16, pipeline/published.h):
// a checkpoint in the released Lightning layout with small random weights, written by torch
// (tests/fixtures/published/gen_released_mv.py), and the published sampler run on it by PyTorch with
// noise from the fixture file. m23 reads the same checkpoint, encodes the caption with m23's CLIP on
// the CLIP fixture's weights, and must follow PyTorch's chain step by step, to 1e-4 over all 100 steps.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "diffusion/sampler.h"
#include "diffusion/schedule.h"
#include "nn/models/clip_text.h"
#include "pipeline/published.h"
#include "pipeline/sample.h"
#include "tensor/error.h"
#include "tensor/io_npy.h"
#include "tensor/io_safetensors.h"
#include "tests/fixture.h"
#include "tests/test_util.h"

namespace {

using namespace m23;
using m23::testing::error_of;
namespace fs = std::filesystem;

fs::path fixture(const char* name) { return fs::path(M23_FIXTURES_DIR) / "published" / name; }
fs::path clip_fixture() { return fs::path(M23_FIXTURES_DIR) / "clip" / "openai.pt"; }

// Captions -> the CLIP fixture model's last hidden state of fixed ids (the fixture's caption and the
// empty caption; its vocabulary is 200 ids, so not CLIP's tokenizer, which test_text tests).
class FixtureText : public nn::TextEncoder {
 public:
  FixtureText(std::shared_ptr<const nn::ClipTextModel> clip, std::map<std::string, std::vector<int64_t>> ids)
      : TextEncoder("fixture-clip", clip->config().width, clip->config().context),
        clip_(std::move(clip)),
        ids_(std::move(ids)) {}
  nn::TextMemory encode(const std::vector<std::string>& captions) override {
    const int64_t T = clip_->config().context, W = clip_->config().width,
                  B = static_cast<int64_t>(captions.size());
    std::vector<int64_t> all;
    nn::TextMemory m;
    for (const std::string& c : captions) {
      const std::vector<int64_t>& row = ids_.at(c);
      all.insert(all.end(), row.begin(), row.end());
      m.lengths.push_back(std::max_element(row.begin(), row.end()) - row.begin() + 1);  // through end-of-text
    }
    const Tensor h = clip_->forward(all, B).hidden;  // (B, T, W)
    m.tokens = Tensor::zeros({B, T, W});
    for (int64_t b = 0; b < B; ++b)
      for (int64_t t = 0; t < m.lengths[b]; ++t)
        for (int64_t w = 0; w < W; ++w) m.tokens.data()[(b * T + t) * W + w] = h.data()[(b * T + t) * W + w];
    return m;
  }

 private:
  std::shared_ptr<const nn::ClipTextModel> clip_;
  std::map<std::string, std::vector<int64_t>> ids_;
};

std::shared_ptr<nn::Denoiser> load_fixture_model(const fs::path& path) {
  const pipeline::PublishedState st = pipeline::read_published_state(path);
  std::map<std::string, const HostArray*> by;
  for (const auto& [n, a] : st.tensors) by.emplace(n, &a);
  const nn::DenoiserConfig c = pipeline::infer_denoiser_config(
      [&](const std::string& k) { return by.count(k) ? by.at(k) : nullptr; }, path.string(), 4);
  Generator g(0);
  auto model = std::make_shared<nn::Denoiser>(c, g);
  pipeline::load_denoiser_state(*model, st.tensors, path.string());
  model->eval();
  return model;
}

// Runs the published sampler (DDPM, 100 steps) with the fixture's noise; returns x_{t-1} after each
// step t = 99 .. 0 (the model's input at step t-1 is x_{t-1}; the last is the returned sample).
std::vector<Tensor> run_chain(nn::Denoiser& model, nn::TextEncoder& text, const testing::Fixture& fx,
                              double guidance) {
  const Tensor noise = fx("noise");  // (100, 1, 4, 44, 8)
  const Shape shape({1, 4, 44, 8});
  const int64_t n = shape.numel();
  int drawn = 0;
  diffusion::SamplerHooks hooks;
  hooks.noise = [&](const Shape& s, Generator&) {
    REQUIRE(s == shape);
    REQUIRE(drawn < 100);
    return Tensor::from_data(shape, noise.data() + (drawn++) * n);
  };
  const diffusion::Model inner =
      pipeline::denoiser_model(model, text, {"caption"}, fx("cam"), guidance, pipeline::UncondCamera::Zero);
  std::vector<Tensor> xs;
  int64_t expect_t = 99;
  const diffusion::Model recording = [&](const Tensor& x, int64_t t) {
    CHECK(t == expect_t--);
    if (t < 99) xs.push_back(x.clone());
    return inner(x, t);
  };
  Generator gen(1);
  xs.push_back(diffusion::sample(diffusion::make_schedule(), shape, recording, {}, gen, hooks));
  CHECK(drawn == 100);  // x_T and the steps 99 .. 1
  return xs;
}

double max_abs_diff(const Tensor& a, const float* b) {
  double m = 0;
  for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, std::abs(static_cast<double>(a.data()[i]) - b[i]));
  return m;
}

}  // namespace

TEST_CASE("published channel statistics: ALL_200H_NR, 44 channels in SPEC's order (image y down)") {
  const pipeline::ChannelStats s = pipeline::published_channel_stats();
  REQUIRE(s.channels() == 44);
  const std::vector<float> m = s.mean.to_vector(), sd = s.std.to_vector();
  for (float v : sd) CHECK(v > 0);
  // A few entries as the published table prints them.
  CHECK(m[0] == doctest::Approx(1.0140e-02));
  CHECK(m[19] == doctest::Approx(6.9542e-01));  // joint 10 (left foot) y
  CHECK(sd[43] == doctest::Approx(0.0063));
  const auto y = [&](int joint) { return m[2 * (joint - 1) + 1]; };
  CHECK(y(10) > y(7));  // feet below ankles below knees below hips below the pelvis below the neck
  CHECK(y(7) > y(4));
  CHECK(y(4) > y(1));
  CHECK(y(1) > 0);
  CHECK(y(12) < y(3));
  CHECK(y(15) < y(12));
}

TEST_CASE(
    "a released Lightning checkpoint: the denoiser under pipeline.denoisermv., its sizes and settings") {
  const pipeline::PublishedState st = pipeline::read_published_state(fixture("released_mv.ckpt"));
  CHECK(st.prefix == "state_dict.pipeline.denoisermv.");
  CHECK(st.step == 123456);
  CHECK(st.format.find("Lightning checkpoint") != std::string::npos);
  CHECK(st.hyper_parameters.find("\"num_heads\":4") != std::string::npos);
  CHECK(pipeline::is_published_checkpoint(fixture("released_mv.ckpt")));
  const auto model = load_fixture_model(fixture("released_mv.ckpt"));
  const nn::DenoiserConfig& c = model->config();
  CHECK(c.multiview);
  CHECK(c.dim == 32);
  CHECK(c.layers == 2);
  CHECK(c.ff == 64);
  CHECK(c.text_dim == 16);
  CHECK(c.max_len == 300);
  CHECK(c.channels == 44);
}

TEST_CASE(
    "the published sampler on the released layout: m23's chain equals PyTorch's to 1e-4 at every step") {
  const testing::Fixture fx("published", "ddpm");
  auto model = load_fixture_model(fixture("released_mv.ckpt"));
  auto clip = nn::ClipTextModel::load(clip_fixture(), 2);
  FixtureText text(clip, {{"caption", fx.ints("ids")}, {"", fx.ints("empty")}});
  const Tensor traj = fx("traj");  // (100, 1, 4, 44, 8)
  const int64_t n = 4 * 44 * 8;
  SUBCASE("guidance 1.0 (the released run's), all 100 steps") {
    const std::vector<Tensor> xs = run_chain(*model, text, fx, 1.0);
    REQUIRE(xs.size() == 100);
    double worst = 0;
    for (int s = 0; s < 100; ++s) worst = std::max(worst, max_abs_diff(xs[s], traj.data() + s * n));
    MESSAGE("max |m23 - torch| over 100 steps: " << worst);
    CHECK(worst <= 1e-4);
    // Not a chain of zeros: the sample moved away from the noise.
    CHECK(max_abs_diff(xs[99], fx("noise").data()) > 0.1);
  }
  SUBCASE("guidance 2.5: the unconditional rows (empty caption, zero cameras) too") {
    const std::vector<Tensor> xs = run_chain(*model, text, fx, 2.5);
    const Tensor tg = fx("traj_g");  // after steps 90, 80, .., 0
    double worst = 0;
    for (int k = 0; k < 10; ++k) worst = std::max(worst, max_abs_diff(xs[9 + 10 * k], tg.data() + k * n));
    MESSAGE("max |m23 - torch| (guidance 2.5): " << worst);
    CHECK(worst <= 1e-4);
  }
}

TEST_CASE("a published state dict that does not fit: one error naming the file and the key") {
  testing::TempDir dir;
  const pipeline::PublishedState st = pipeline::read_published_state(fixture("released_mv.ckpt"));
  const auto write = [&](const std::string& name, const std::function<void(SafeTensorsFile&)>& edit) {
    SafeTensorsFile f;
    for (const auto& [k, a] : st.tensors) f.add("pipeline.denoisermv." + k, a);
    edit(f);
    const fs::path p = dir / name;
    write_safetensors(p, f);
    return p;
  };
  const auto load = [&](const fs::path& p) {
    return error_of([&] {
      pipeline::LoadOverrides o;
      o.text_encoder = "clip:" + clip_fixture().string();
      pipeline::load_published(p, o);
    });
  };
  SUBCASE("a converted state dict (m23-data convert) is a published checkpoint too") {
    const fs::path p = write("ok.safetensors", [](SafeTensorsFile&) {});
    CHECK(pipeline::is_published_checkpoint(p));
    CHECK(pipeline::read_published_state(p).prefix == "pipeline.denoisermv.");
  }
  SUBCASE("missing parameter") {
    const fs::path p = write("missing.safetensors", [](SafeTensorsFile& f) {
      f.tensors.erase(std::find_if(f.tensors.begin(), f.tensors.end(), [](const auto& e) {
        return e.first.find("layers.1.norm2.bias") != std::string::npos;
      }));
    });
    const std::string e = load(p);
    CHECK(e.find("missing key 'seqTransDecoder.layers.1.norm2.bias'") != std::string::npos);
    CHECK(e.find(p.string()) != std::string::npos);
  }
  SUBCASE("unknown key") {
    const fs::path p = write("extra.safetensors", [](SafeTensorsFile& f) {
      f.add("pipeline.denoisermv.seqTransDecoder.layers.0.extra.weight",
            HostArray::zeros(DType::F32, Shape({3})));
    });
    CHECK(load(p).find("unexpected key 'seqTransDecoder.layers.0.extra.weight'") != std::string::npos);
  }
  SUBCASE("two positional tables that differ") {
    const fs::path p = write("pe.safetensors", [](SafeTensorsFile& f) {
      for (auto& [k, a] : f.tensors)
        if (k.find("embed_timestep.sequence_pos_encoder.pe") != std::string::npos) {
          std::vector<float> v = a.to_float();
          v[5] += 1e-4f;
          a = HostArray::from_values(a.shape, v);
        }
    });
    CHECK(load(p).find("is not the same table as") != std::string::npos);
  }
  SUBCASE("a non-finite weight") {
    const fs::path p = write("nan.safetensors", [](SafeTensorsFile& f) {
      for (auto& [k, a] : f.tensors)
        if (k.find("embed_text.weight") != std::string::npos) {
          std::vector<float> v = a.to_float();
          v[0] = NAN;
          a = HostArray::from_values(a.shape, v);
        }
    });
    CHECK(load(p).find("'embed_text.weight' holds a non-finite value") != std::string::npos);
  }
  SUBCASE("no CLIP given, or the pooled feature") {
    const fs::path p = write("ok.safetensors", [](SafeTensorsFile&) {});
    CHECK(error_of([&] { pipeline::load_published(p, {}); }).find("--text-encoder clip:ViT-B-32.pt") !=
          std::string::npos);
    pipeline::LoadOverrides o;
    o.text_encoder = "clip-pooled:" + clip_fixture().string();
    CHECK(error_of([&] { pipeline::load_published(p, o); }).find("token features") != std::string::npos);
  }
  SUBCASE("statistics of the wrong size") {
    const fs::path p = write("ok.safetensors", [](SafeTensorsFile&) {});
    save_npy(dir / "stats.npy", Tensor::ones({2, 40}));
    pipeline::LoadOverrides o;
    o.text_encoder = "clip:" + clip_fixture().string();
    o.clip_vocab = (dir / "no-vocab.txt.gz").string();
    o.stats = (dir / "stats.npy").string();
    const std::string e = error_of([&] { pipeline::load_published(p, o); });
    INFO(e);
    CHECK(e.find("stats.npy: expected (2, 44) (mean, std), got (2, 40)") != std::string::npos);
  }
}
