#include "nn/modules/checkpoint.h"

#include <charconv>
#include <cmath>
#include <set>

#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/io_safetensors.h"

namespace m23::nn {

namespace {

constexpr const char* kFormat = "m23-checkpoint-1";
const std::string kOptimAvg = "optim.exp_avg.";
const std::string kOptimAvgSq = "optim.exp_avg_sq.";
const std::string kOptimStep = "optim.step.";
const std::string kEma = "ema.";
const std::string kRng = "rng.";

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }
bool is_model_key(const std::string& k) { return !starts_with(k, "optim.") && !starts_with(k, kEma); }

template <class T = int64_t>
T parse_int(const std::string& s, const std::string& key, const std::filesystem::path& path) {
  T v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  M23_CHECK(ec == std::errc() && end == s.data() + s.size(),
            "checkpoint {}: metadata '{}' = '{}' is not an integer", path.string(), key, s);
  return v;
}

// A short list of names for messages: "a, b, c (and 7 more)".
std::string name_list(const std::vector<std::string>& names, size_t max = 8) {
  std::string out;
  for (size_t i = 0; i < names.size() && i < max; ++i) out += (i ? ", " : "") + names[i];
  if (names.size() > max) out += fmt::format(" (and {} more)", names.size() - max);
  return out;
}

struct FileContent {
  std::map<std::string, Tensor> tensors;
  std::map<std::string, std::string> meta;
};

FileContent read_file(const std::filesystem::path& path, bool allow_foreign = false) {
  FileContent f;
  std::map<std::string, std::string> dtypes;
  f.tensors = load_safetensors(path, &f.meta, &dtypes);
  auto it = f.meta.find("format");
  if (!(allow_foreign && it == f.meta.end())) {
    M23_CHECK(it != f.meta.end() && it->second == kFormat,
              "checkpoint {}: not an m23 checkpoint (metadata 'format' is {}, expected '{}')", path.string(),
              it == f.meta.end() ? std::string("absent") : "'" + it->second + "'", kFormat);
    // m23 writes every tensor as F32: another dtype is a file changed after it was written, whose
    // values would be converted into something else than what was trained.
    for (const auto& [name, dtype] : dtypes)
      M23_CHECK(dtype == "F32", "checkpoint {}: tensor '{}' is {} in the file; m23 checkpoints hold F32 only",
                path.string(), name, dtype);
  }
  // Every value finite: a NaN in a weight, a moment or the EMA would only show later, as NaN motions.
  for (const auto& [name, t] : f.tensors) {
    const float* d = t.data();
    for (int64_t i = 0, n = t.numel(); i < n; ++i)
      M23_CHECK(std::isfinite(d[i]),
                "checkpoint {}: tensor '{}' has a non-finite value ({}) at element {} of {}", path.string(),
                name, d[i], i, n);
  }
  return f;
}

CheckpointInfo info_of(const FileContent& f, const std::filesystem::path& path) {
  CheckpointInfo info;
  for (const auto& [k, v] : f.meta) {
    if (!f.meta.contains("format")) {
      info.extra[k] = v;  // a foreign file: its metadata as it is
    } else if (k == "step") {
      info.step = parse_int(v, k, path);
      M23_CHECK(info.step >= 0, "checkpoint {}: metadata 'step' = {} must be >= 0", path.string(), info.step);
    } else if (k == "config") {
      info.config = v;
    } else if (k != "format" && k != "optim" && k != "ema.decay" && !starts_with(k, kOptimStep) &&
               !starts_with(k, kRng)) {
      info.extra[k] = v;
    }
  }
  return info;
}

// Checks a file tensor against the model's parameter of the same name.
void check_shape(const std::string& key, const Tensor& file_t, const Tensor& param,
                 const std::filesystem::path& path) {
  M23_CHECK(file_t.shape() == param.shape(),
            "checkpoint {}: key '{}' has shape {} in the file but {} in the model", path.string(), key,
            file_t.shape(), param.shape());
}

}  // namespace

void save_checkpoint(const std::filesystem::path& path, const Module& model, const CheckpointInfo& info,
                     const CheckpointExtras& extras) {
  std::map<std::string, Tensor> tensors;
  std::map<std::string, std::string> meta{
      {"format", kFormat}, {"step", std::to_string(info.step)}, {"config", info.config}};
  for (const auto& [n, p] : model.named_parameters()) {
    M23_CHECK(is_model_key(n),
              "save_checkpoint {}: parameter name '{}' starts with 'optim.' or 'ema.', which are reserved "
              "for the optimizer and EMA state",
              path.string(), n);
    tensors[n] = p.detach();
  }
  if (extras.optim) {
    meta["optim"] = "adamw";
    for (const auto& [n, s] : extras.optim->state()) {
      tensors[kOptimAvg + n] = s.exp_avg;
      tensors[kOptimAvgSq + n] = s.exp_avg_sq;
      meta[kOptimStep + n] = std::to_string(s.step);
    }
  }
  if (extras.ema) {
    meta["ema.decay"] = fmt::format("{}", extras.ema->decay());
    for (const auto& [n, e] : extras.ema->shadow()) tensors[kEma + n] = e;
  }
  for (const auto& [name, g] : extras.generators) {
    M23_CHECK(g != nullptr, "save_checkpoint {}: generator '{}' is null", path.string(), name);
    meta[kRng + name] = fmt::format("{} {}", g->seed(), g->offset());
  }
  for (const auto& [k, v] : info.extra) {
    M23_CHECK(!meta.contains(k) && !starts_with(k, kOptimStep) && !starts_with(k, kRng),
              "save_checkpoint {}: extra metadata key '{}' collides with a reserved key", path.string(), k);
    meta[k] = v;
  }
  save_safetensors(path, tensors, meta);
}

CheckpointInfo read_checkpoint_info(const std::filesystem::path& path) {
  return info_of(read_file(path), path);
}

CheckpointInfo load_checkpoint(const std::filesystem::path& path, Module& model,
                               const CheckpointExtras& extras) {
  const FileContent f = read_file(path);
  const auto params = model.named_parameters();

  // ---- validate everything first ----
  std::set<std::string> model_names;
  std::vector<std::string> missing, unexpected;
  for (const auto& [n, p] : params) {
    model_names.insert(n);
    auto it = f.tensors.find(n);
    if (it == f.tensors.end()) {
      missing.push_back(n);
      continue;
    }
    check_shape(n, it->second, p, path);
  }
  for (const auto& [k, t] : f.tensors)
    if (is_model_key(k) && !model_names.contains(k)) unexpected.push_back(k);
  M23_CHECK(missing.empty(), "checkpoint {}: missing key{} '{}' (the model has {} parameters, the file {})",
            path.string(), missing.size() > 1 ? "s" : "", name_list(missing), params.size(),
            f.tensors.size());
  M23_CHECK(unexpected.empty(), "checkpoint {}: unexpected key{} '{}' (not a parameter of the model)",
            path.string(), unexpected.size() > 1 ? "s" : "", name_list(unexpected));

  std::map<std::string, AdamState> optim_state;
  if (extras.optim) {
    M23_CHECK(f.meta.contains("optim"), "checkpoint {}: no optimizer state in the file (saved without it)",
              path.string());
    for (const auto& [k, v] : f.meta) {
      if (!starts_with(k, kOptimStep)) continue;
      const std::string n = k.substr(kOptimStep.size());
      auto avg = f.tensors.find(kOptimAvg + n), avg_sq = f.tensors.find(kOptimAvgSq + n);
      M23_CHECK(avg != f.tensors.end() && avg_sq != f.tensors.end(),
                "checkpoint {}: optimizer state of '{}' is incomplete (missing key '{}')", path.string(), n,
                avg == f.tensors.end() ? kOptimAvg + n : kOptimAvgSq + n);
      optim_state[n] = AdamState{parse_int(v, k, path), avg->second, avg_sq->second};
    }
    for (const auto& [k, t] : f.tensors)
      if ((starts_with(k, kOptimAvg) && !optim_state.contains(k.substr(kOptimAvg.size()))) ||
          (starts_with(k, kOptimAvgSq) && !optim_state.contains(k.substr(kOptimAvgSq.size()))))
        throw Error(
            fmt::format("checkpoint {}: optimizer key '{}' has no step in the metadata", path.string(), k));
    // Validates names and shapes against the optimizer's parameters; applied only below.
    try {
      AdamW probe(extras.optim->params(), extras.optim->options());
      probe.load_state(optim_state);
    } catch (const Error& e) {
      throw Error(fmt::format("checkpoint {}: {}", path.string(), e.what()));
    }
  }
  std::map<std::string, Tensor> ema_shadow;
  if (extras.ema) {
    M23_CHECK(f.meta.contains("ema.decay"), "checkpoint {}: no EMA weights in the file (saved without them)",
              path.string());
    for (const auto& [k, t] : f.tensors)
      if (starts_with(k, kEma)) ema_shadow[k.substr(kEma.size())] = t;
    for (const auto& [n, e] : extras.ema->shadow()) {
      auto it = ema_shadow.find(n);
      M23_CHECK(it != ema_shadow.end(), "checkpoint {}: missing key '{}'", path.string(), kEma + n);
      M23_CHECK(it->second.shape() == e.shape(),
                "checkpoint {}: key '{}' has shape {} in the file but {} in the EMA", path.string(), kEma + n,
                it->second.shape(), e.shape());
    }
    M23_CHECK(ema_shadow.size() == extras.ema->shadow().size(),
              "checkpoint {}: the file has {} EMA weights, the EMA {}", path.string(), ema_shadow.size(),
              extras.ema->shadow().size());
  }

  std::vector<std::pair<Generator*, std::pair<uint64_t, uint64_t>>> rng_states;
  for (const auto& [name, g] : extras.generators) {
    M23_CHECK(g != nullptr, "checkpoint {}: generator '{}' is null", path.string(), name);
    auto it = f.meta.find(kRng + name);
    M23_CHECK(it != f.meta.end(), "checkpoint {}: no state for generator '{}' (metadata '{}')", path.string(),
              name, kRng + name);
    const std::string& v = it->second;
    const size_t sp = v.find(' ');
    M23_CHECK(sp != std::string::npos, "checkpoint {}: metadata '{}' = '{}' is not '<seed> <offset>'",
              path.string(), it->first, v);
    rng_states.push_back({g,
                          {parse_int<uint64_t>(v.substr(0, sp), it->first, path),
                           parse_int<uint64_t>(v.substr(sp + 1), it->first, path)}});
  }

  // ---- apply ----
  {
    NoGradGuard ng;
    for (const auto& [n, p] : params) {
      Tensor dst = p;
      dst.copy_(f.tensors.at(n));
    }
  }
  if (extras.optim) extras.optim->load_state(optim_state);
  if (extras.ema) extras.ema->load_shadow(ema_shadow);
  for (const auto& [g, st] : rng_states) g->set_state(st.first, st.second);
  return info_of(f, path);
}

PartialLoadReport load_checkpoint_partial(const std::filesystem::path& path, Module& model,
                                          const PartialLoadOptions& options) {
  const FileContent f = read_file(path, options.allow_foreign);
  const auto params = model.named_parameters();
  PartialLoadReport rep;
  if (options.ema) {
    bool any = false;
    for (const auto& [k, t] : f.tensors) any = any || k.rfind("ema.", 0) == 0;
    M23_CHECK(any, "checkpoint {}: no EMA weights to load (an exported model or a run without EMA)",
              path.string());
  }
  // The file's tensor for parameter n: its EMA entry when asked for and present.
  auto source = [&](const std::string& n) {
    if (options.ema) {
      auto e = f.tensors.find("ema." + n);
      if (e != f.tensors.end()) return e;
    }
    return f.tensors.find(n);
  };
  std::set<std::string> model_names;
  for (const auto& [n, p] : params) {
    model_names.insert(n);
    auto it = source(n);
    if (it == f.tensors.end()) {
      rep.missing.push_back(n);
      continue;
    }
    check_shape(n, it->second, p, path);
    rep.loaded.push_back(n);
  }
  for (const auto& [k, t] : f.tensors)
    if (is_model_key(k) && !model_names.contains(k)) rep.unexpected.push_back(k);
  M23_CHECK(options.ignore_unexpected || rep.unexpected.empty(),
            "checkpoint {}: unexpected key{} '{}' (not a parameter of the model; set ignore_unexpected to "
            "skip them)",
            path.string(), rep.unexpected.size() > 1 ? "s" : "", name_list(rep.unexpected));
  {
    NoGradGuard ng;
    for (const auto& [n, p] : params) {
      auto it = source(n);
      if (it == f.tensors.end()) continue;
      Tensor dst = p;
      dst.copy_(it->second);
    }
  }
  rep.info = info_of(f, path);
  return rep;
}

}  // namespace m23::nn
