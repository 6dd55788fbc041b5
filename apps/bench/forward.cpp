#include "apps/bench/forward.h"

#include <fmt/format.h>

#include <cmath>
#include <map>
#include <set>
#include <string_view>

#include "nn/models/denoiser.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/io_safetensors.h"

namespace m23::bench {
namespace {

constexpr std::string_view kPeBuffers[] = {"sequence_pos_encoder.pe",
                                           "embed_timestep.sequence_pos_encoder.pe"};

const HostArray& need(const SafeTensorsFile& f, const std::filesystem::path& path, const std::string& key) {
  const HostArray* a = f.find(key);
  M23_CHECK(a != nullptr, "forward: {}: missing key '{}'", path.string(), key);
  return *a;
}

// The model's sizes from its weights' shapes.
nn::DenoiserConfig infer_config(const SafeTensorsFile& w, const ForwardArgs& a) {
  nn::DenoiserConfig c;
  c.multiview = a.model == "mv";
  c.heads = a.heads;
  c.dropout = 0;
  const HostArray& in = need(w, a.checkpoint, "input_process.poseEmbedding.weight");
  M23_CHECK(in.shape.ndim() == 2, "forward: {}: input_process.poseEmbedding.weight must be 2-D, got {}",
            a.checkpoint.string(), in.shape.str());
  c.dim = in.shape[0];
  c.channels = in.shape[1];
  c.text_dim = need(w, a.checkpoint, "embed_text.weight").shape[1];
  c.ff = need(w, a.checkpoint, "seqTransDecoder.layers.0.linear1.weight").shape[0];
  c.layers = 0;
  while (w.find(fmt::format("seqTransDecoder.layers.{}.linear1.weight", c.layers))) ++c.layers;
  if (c.multiview) c.cam_dim = need(w, a.checkpoint, "embed_cam.weight").shape[1];
  if (const HostArray* pe = w.find(std::string(kPeBuffers[0]))) c.max_len = pe->shape[0];
  M23_CHECK(c.dim % c.heads == 0, "forward: width {} of {} is not divisible by --heads {}", c.dim,
            a.checkpoint.string(), c.heads);
  return c;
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
  const SafeTensorsFile w = read_safetensors(a.checkpoint);
  const nn::DenoiserConfig cfg = infer_config(w, a);
  Generator gen(0);
  nn::Denoiser model(cfg, gen);
  model.eval();

  // Every file key is a parameter or a checked buffer; every parameter is in the file.
  std::map<std::string, Tensor> params;
  for (const auto& [name, p] : model.named_parameters()) params.emplace(name, p);
  Tensor pe_loaded;
  std::string pe_key;
  for (const auto& [key, arr] : w.tensors) {
    bool buffer = false;
    for (std::string_view b : kPeBuffers) buffer = buffer || key == b;
    if (buffer) {
      // Loaded as the model's state (torch's float32 table differs from m23's by up to ~4e-4).
      // The published code stores the one table twice (the timestep embedder shares it): the two
      // must agree exactly.
      auto& pe = static_cast<nn::PositionalEncoding&>(model.submodule("sequence_pos_encoder"));
      const Tensor table = arr.to_tensor();
      if (pe_loaded.defined()) {
        M23_CHECK(table.shape() == pe_loaded.shape() && table.to_vector() == pe_loaded.to_vector(),
                  "forward: {}: buffer '{}' is not the same table as '{}'", a.checkpoint.string(), key,
                  pe_key);
        continue;
      }
      try {
        pe.set_pe(table);
      } catch (const Error& e) {
        throw Error(fmt::format("forward: {}: buffer '{}': {}", a.checkpoint.string(), key, e.what()));
      }
      pe_loaded = table;
      pe_key = key;
      continue;
    }
    auto it = params.find(key);
    M23_CHECK(it != params.end(), "forward: {}: unexpected key '{}' (not a parameter of the {} model {})",
              a.checkpoint.string(), key, a.model, cfg.str());
    M23_CHECK(arr.shape == it->second.shape(), "forward: {}: '{}' has shape {}, the model's is {}",
              a.checkpoint.string(), key, arr.shape.str(), it->second.shape().str());
  }
  {
    NoGradGuard g;
    for (auto& [name, p] : params) {
      const HostArray& arr = need(w, a.checkpoint, name);
      p.copy_(arr.to_tensor());
    }
  }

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
