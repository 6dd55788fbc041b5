#pragma once
// Internal to pipeline/'s .cpp files (nlohmann::json is a private dependency of m23::pipeline):
// the JSON metadata of the checkpoints the pipeline writes (nn/checkpoint.h CheckpointInfo::config),
// read in one place.
#include <fmt/format.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "pipeline/stage.h"
#include "pipeline/views.h"
#include "tensor/error.h"
#include "text/vocabulary.h"

namespace m23::pipeline::detail {

using json = nlohmann::json;

// j[key] as a T; a missing key or one of another type is an error naming `where` and the key.
template <class T>
T json_get(const json& j, const char* key, const std::string& where) {
  M23_CHECK(j.contains(key), "{}: missing key '{}'", where, key);
  try {
    return j.at(key).get<T>();
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: key '{}': {}", where, key, e.what()));
  }
}

// The metadata object of the checkpoint at `path`, which must be JSON with "format": `format`
// (an m23 `kind` checkpoint). Errors start with `where`.
json read_checkpoint_json(const std::filesystem::path& path, const std::string& where, const char* format,
                          const char* kind);

// A trainer checkpoint's metadata (pipeline/trainer.h writes it, trainer_meta).
struct TrainerMeta {
  TrainerConfig cfg;
  text::Vocabulary vocab;
  ChannelStats stats;
  bool exported = false;  // export_trained: the weights only (the EMA's), no optimizer or EMA state
  json raw;               // the whole metadata object
};
TrainerMeta read_trainer_meta(const std::filesystem::path& path);
json trainer_meta(const TrainerConfig& cfg, const text::Vocabulary& vocab, const ChannelStats& stats,
                  const std::string& denoiser);

}  // namespace m23::pipeline::detail
