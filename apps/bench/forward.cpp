#include "apps/bench/forward.h"

#include <fmt/format.h>

#include <cmath>
#include <map>
#include <set>
#include <string_view>

#include "nn/models/denoiser.h"
#include "pipeline/published.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/io_safetensors.h"

namespace m23::bench {
namespace {

const HostArray& need(const SafeTensorsFile& f, const std::filesystem::path& path, const std::string& key) {
  const HostArray* a = f.find(key);
  M23_CHECK(a != nullptr, "forward: {}: missing key '{}'", path.string(), key);
  return *a;
}

Tensor input(const SafeTensorsFile& f, const std::filesystem::path& path, const std::string& key, DType dtype,
             int ndim) {
  const HostArray& a = need(f, path, key);
  M23_CHECK(a.dtype == dtype && a.shape.ndim() == ndim, "forward: {}: '{}' must be {}-D {}, got {} {}",
            path.string(), key, ndim, dtype_name(dtype), dtype_name(a.dtype), a.shape.str());
  return a.to_tensor();
}

std::vector<int64_t> input_i64(const SafeTensorsFile& f, const std::filesystem::path& path,
                               const std::string& key) {
  const HostArray& a = need(f, path, key);
  M23_CHECK(a.dtype == DType::I64 && a.shape.ndim() == 1, "forward: {}: '{}' must be 1-D int64, got {} {}",
            path.string(), key, dtype_name(a.dtype), a.shape.str());
  return a.to_int64();
}

}  // namespace

void run_forward(const ForwardArgs& a) {
  M23_CHECK(a.model == "2d" || a.model == "mv", "forward: --model must be 2d or mv, got '{}'", a.model);
  // The state dict of a safetensors file or a PyTorch file (the released .ckpt's too), read and
  // loaded as m23-sample reads a published checkpoint (pipeline/published.h).
  const std::string source = fmt::format("forward: {}", a.checkpoint.string());
  const pipeline::PublishedState st = pipeline::read_published_state(a.checkpoint);
  std::map<std::string, const HostArray*> by_name;
  for (const auto& [n, arr] : st.tensors) by_name.emplace(n, &arr);
  nn::DenoiserConfig cfg = pipeline::infer_denoiser_config(
      [&](const std::string& k) -> const HostArray* {
        auto it = by_name.find(k);
        return it == by_name.end() ? nullptr : it->second;
      },
      source, a.heads);
  M23_CHECK(cfg.multiview == (a.model == "mv"), "{}: --model {}, but the weights are a {} denoiser", source,
            a.model, cfg.multiview ? "multi-view" : "2D");
  Generator gen(0);
  nn::Denoiser model(cfg, gen);
  model.eval();
  pipeline::load_denoiser_state(model, st.tensors, source);

  const SafeTensorsFile in = read_safetensors(a.inputs);
  const Tensor x = input(in, a.inputs, "x", DType::F32, 4), text = input(in, a.inputs, "text", DType::F32, 3);
  const std::vector<int64_t> t = input_i64(in, a.inputs, "t"), text_len = input_i64(in, a.inputs, "text_len"),
                             length = input_i64(in, a.inputs, "length");
  Tensor cam;
  if (in.find("cam")) {
    M23_CHECK(cfg.multiview, "forward: {}: 'cam' given to the 2d model", a.inputs.string());
    cam = input(in, a.inputs, "cam", DType::F32, 3);
  }
  for (const Tensor* v : std::initializer_list<const Tensor*>{&x, &text, &cam})
    if (v->defined())
      for (float e : v->to_vector())
        M23_CHECK(std::isfinite(e), "forward: {}: non-finite input", a.inputs.string());
  Tensor out;
  try {
    NoGradGuard g;
    out = model.forward(x, t, text, text_len, length, cam);
  } catch (const Error& e) {
    throw Error(fmt::format("forward: {}: {}", a.inputs.string(), e.what()));
  }
  save_safetensors(a.output, {{"x0", out}}, {{"model", cfg.str()}});
  fmt::print("forward: {} model {} ({} parameters) on {} -> {} x0 {}\n", a.model, cfg.str(),
             model.num_parameters(), a.inputs.string(), a.output.string(), out.shape().str());
}

}  // namespace m23::bench
