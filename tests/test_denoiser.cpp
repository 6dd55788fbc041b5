// The Motion-2-to-3 denoisers against the peer (../shared/peer/torch_m23.py's Denoiser, shrunk; the
// fixtures come from tests/fixtures/gen_denoiser_fixtures.py): the parameter names and order, the
// output and every gradient; then the properties the training stages rely on — a fresh multi-view
// model's camera embedding adds nothing, padded frames and text tokens do not reach valid outputs,
// the frozen base of the multi-view stage, presets and errors.
#include <doctest/doctest.h>

#include <fstream>
#include <string>
#include <vector>

#include "nn/models/denoiser.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tests/fixture.h"
#include "tests/nn_test_util.h"

using namespace m23;
using namespace m23::nn;

namespace {

const std::filesystem::path kDir = std::filesystem::path(M23_FIXTURES_DIR) / "denoiser";
Tensor fx(const std::string& c, const std::string& k) { return m23::testing::Fixture("denoiser", c)(k); }
std::vector<int64_t> fxi(const std::string& c, const std::string& k) {
  return m23::testing::Fixture("denoiser", c).ints(k);
}

DenoiserConfig tiny(bool mv) {
  DenoiserConfig c;
  c.dim = 16;
  c.heads = 2;
  c.ff = 24;
  c.layers = 2;
  c.dropout = 0;
  c.max_len = 128;
  c.multiview = mv;
  return c;
}

}  // namespace

TEST_CASE("Denoiser matches the peer's MDM2DMV and MDM2D: names, output, every gradient") {
  for (const std::string c : {"mv", "2d"}) {
    INFO("case ", c);
    Generator gen(0);
    Denoiser model(tiny(c == "mv"), gen);
    // Parameter names and order as the peer's named_parameters().
    std::ifstream names_file(kDir / (c + "__names.txt"));
    std::vector<std::string> want;
    for (std::string line; std::getline(names_file, line);) want.push_back(line);
    std::vector<std::string> got;
    for (const auto& [n, p] : model.named_parameters()) got.push_back(n);
    std::vector<std::string> want_sorted = want, got_sorted = got;
    std::sort(want_sorted.begin(), want_sorted.end());
    std::sort(got_sorted.begin(), got_sorted.end());
    REQUIRE(got_sorted == want_sorted);  // the peer's names, each once
    // The order is the published code's, not the peer's (whose fixture lists embed_timestep first):
    // MDM2DMV._build_model in zju3dv/Motion-2-to-3 hmr4d/network/mas/mdm_mv.py registers
    // input_process, embed_text, embed_cam, (sequence_pos_encoder, no parameters) embed_timestep,
    // the decoder, output_process and then root_process; MDM2D the same without the camera and root.
    std::vector<std::string> modules;
    for (const std::string& n : got) {
      const std::string top = n.substr(0, n.find('.'));
      if (modules.empty() || modules.back() != top) modules.push_back(top);
    }
    const std::vector<std::string> published =
        c == "mv"
            ? std::vector<std::string>{"input_process",   "embed_text",     "embed_cam",   "embed_timestep",
                                       "seqTransDecoder", "output_process", "root_process"}
            : std::vector<std::string>{"input_process", "embed_text", "embed_timestep", "seqTransDecoder",
                                       "output_process"};
    CHECK(modules == published);
    // Within each module, the peer's order (every layer's parameters as torch lists them).
    for (const std::string& m : published) {
      std::vector<std::string> g, w;
      for (const std::string& n : got)
        if (n.rfind(m + ".", 0) == 0) g.push_back(n);
      for (const std::string& n : want)
        if (n.rfind(m + ".", 0) == 0) w.push_back(n);
      INFO(m);
      CHECK(g == w);
    }
    {
      NoGradGuard g;
      for (auto& [n, p] : model.named_parameters()) {
        const Tensor v = fx(c, "param." + n);
        REQUIRE(v.shape() == p.shape());
        p.copy_(v);
      }
    }
    Tensor x = fx(c, "x");
    x.requires_grad_(true);
    const Tensor cam = c == "mv" ? fx(c, "cam") : Tensor();
    const Tensor out =
        model.forward(x, fxi(c, "t"), fx(c, "text"), fxi(c, "text_len"), fxi(c, "length"), cam);
    m23::testing::expect_close(out, fx(c, "out"), c + " out", 2e-5, 2e-5);
    sum(out * fx(c, "R")).backward();
    m23::testing::expect_close(x.grad(), fx(c, "grad_x"), c + " grad_x", 2e-5, 2e-4);
    for (const auto& [n, p] : model.named_parameters())
      m23::testing::expect_close(p.grad(), fx(c, "grad." + n), c + " grad." + n, 2e-5, 2e-4);
  }
}

TEST_CASE("Denoiser: masks, the zero-initialised camera embedding, the frozen base") {
  Generator gen(4);
  DenoiserConfig cfg = tiny(true);
  Denoiser mv(cfg, gen);
  const int64_t B = 2, V = 3, F = 9, M = 6;
  Generator data(5);
  Tensor x = randn({B, V, 44, F}, data), text = randn({B, M, 512}, data), cam = randn({B, V, 5}, data);
  const std::vector<int64_t> t = {3, 70}, tl = {4, 6}, len = {5, 9};
  NoGradGuard g;
  const Tensor base = mv.forward(x, t, text, tl, len, cam);
  CHECK(base.shape() == Shape{B, V, 44, F});
  // A fresh camera embedding is zero: with or without cameras, the same output.
  CHECK(m23::testing::same_values(base, mv.forward(x, t, text, tl, len)));
  // Padded frames (>= length) and padded text tokens (>= text_len) do not change valid outputs.
  Tensor x2 = x.clone(), text2 = text.clone();
  for (int64_t v = 0; v < V; ++v)
    for (int64_t ch = 0; ch < 44; ++ch) x2.set({0, v, ch, 7}, 100.f);  // sample 0 has 5 frames
  for (int64_t k = 0; k < 512; ++k) text2.set({0, 5, k}, -50.f);       // sample 0 has 4 tokens
  const Tensor moved = mv.forward(x2, t, text2, tl, len, cam);
  for (int64_t v = 0; v < V; ++v)
    for (int64_t ch = 0; ch < 44; ++ch)
      for (int64_t f = 0; f < 5; ++f)
        CHECK(moved.at({0, v, ch, f}) == doctest::Approx(base.at({0, v, ch, f})));
  // ... but a valid frame does.
  x2.set({0, 1, 3, 2}, 5.f);
  CHECK(mv.forward(x2, t, text2, tl, len, cam).at({0, 1, 3, 2}) != doctest::Approx(base.at({0, 1, 3, 2})));

  // The multi-view stage trains only mv_*, embed_cam and root_process.
  mv.freeze_base();
  int64_t trainable = 0;
  for (const auto& [n, p] : mv.named_trainable_parameters()) {
    INFO(n);
    CHECK((n.find(".mv_") != std::string::npos || n.rfind("embed_cam.", 0) == 0 ||
           n.rfind("root_process.", 0) == 0));
    trainable += p.numel();
  }
  CHECK(trainable ==
        2 * (16 * 2 + 3 * 16 * 16 + 3 * 16 + 16 * 16 + 16 + 16 * 16 + 16) + 5 * 16 + 16 + 16 * 2 + 2);
}

TEST_CASE("Denoiser: the text encoded once gives bitwise the forward of the text") {
  // Sampling encodes the text's keys and values once (encode_text) and reuses them at every step.
  for (const bool multiview : {true, false}) {
    CAPTURE(multiview);
    Generator gen(6);
    DenoiserConfig cfg = tiny(multiview);
    Denoiser model(cfg, gen);
    model.eval();
    const int64_t B = 2, V = multiview ? 3 : 1, F = 9, M = 6;
    Generator data(7);
    const Tensor text = randn({B, M, 512}, data);
    const Tensor cam = multiview ? randn({B, V, 5}, data) : Tensor();
    const std::vector<int64_t> tl = {4, 0}, len = {5, 9};
    NoGradGuard g;
    const DenoiserText enc = model.encode_text(text, tl, V);
    for (const std::vector<int64_t>& t : {std::vector<int64_t>{3, 70}, std::vector<int64_t>{99, 0}}) {
      const Tensor x = randn({B, V, 44, F}, data);
      CHECK(m23::testing::same_values(model.forward(x, t, enc, len, cam),
                                      model.forward(x, t, text, tl, len, cam)));
    }
    // Encoded for other views or another batch: refused.
    const Tensor x = randn({B, V + 1, 44, F}, data);
    CHECK_THROWS_WITH(model.forward(x, std::vector<int64_t>{1, 2}, enc, len),
                      doctest::Contains("encoded text"));
  }
}

TEST_CASE("Denoiser: presets and errors") {
  const DenoiserConfig paper = DenoiserConfig::preset("paper", true);
  CHECK(paper.layers == 8);
  CHECK(paper.dim == 512);
  CHECK(paper.heads == 4);
  CHECK(paper.ff == 1024);
  CHECK(paper.str() == "mv 8x512 h4 ff1024 dropout 0.1");
  CHECK_ERROR(DenoiserConfig::preset("huge", false), "huge", "paper", "small");
  Generator gen(1);
  Denoiser m(tiny(false), gen);
  Generator data(2);
  const Tensor x = randn({1, 1, 44, 4}, data), text = randn({1, 3, 512}, data);
  const std::vector<int64_t> t{1}, tl{3}, len{4};
  NoGradGuard g;
  CHECK_ERROR(m.forward(randn({1, 1, 40, 4}, data), t, text, tl, len), "x must be (B, V, 44, F)");
  CHECK_ERROR(m.forward(x, t, text, tl, std::vector<int64_t>{5}), "length[0] = 5");
  CHECK_ERROR(m.forward(x, t, text, std::vector<int64_t>{4}, len), "text_len[0] = 4");
  CHECK_ERROR(m.forward(x, std::vector<int64_t>{1, 2}, text, tl, len), "entries");
  CHECK_ERROR(m.forward(x, t, text, tl, len, randn({1, 1, 5}, data)), "no camera");
  CHECK_ERROR(m.forward(x, std::vector<int64_t>{500}, text, tl, len), "500");
  CHECK_ERROR(m.freeze_base(), "multi-view");
  DenoiserConfig bad = tiny(true);
  bad.heads = 3;
  CHECK_ERROR(Denoiser(bad, gen), "invalid config");
}
