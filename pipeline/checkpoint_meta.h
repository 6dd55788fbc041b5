#pragma once
// Internal to pipeline/'s .cpp files (nlohmann::json is a private dependency of m23::pipeline):
// the JSON metadata of the checkpoints the pipeline writes (nn/checkpoint.h CheckpointInfo::config),
// read in one place.
#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>
#include <vector>

#include "pipeline/stage.h"
#include "pipeline/views.h"
#include "tensor/error.h"
#include "text/vocabulary.h"

namespace m23::pipeline::detail {

using json = nlohmann::json;

// `v` as a T, checked: a bool must be a JSON boolean; an integer a JSON integer within T's range;
// a float any JSON number within T's range (no narrowing of 1e300 into a float, no 2.5 or 1e66
// truncated into an int64, both undefined behaviour); vectors of them element by element. Anything
// else goes through nlohmann's get<T>. Errors name `where`.
template <class T>
T json_as(const json& v, const std::string& where) {
  if constexpr (std::is_same_v<T, bool>) {
    M23_CHECK(v.is_boolean(), "{}: expected true or false, got {}", where, v.dump());
    return v.get<bool>();
  } else if constexpr (std::is_integral_v<T>) {
    M23_CHECK(v.is_number_integer(), "{}: expected an integer, got {}", where, v.dump());
    if (v.is_number_unsigned()) {
      const uint64_t u = v.get<uint64_t>();
      M23_CHECK(u <= static_cast<uint64_t>(std::numeric_limits<T>::max()), "{}: {} is out of range", where,
                u);
      return static_cast<T>(u);
    }
    const int64_t i = v.get<int64_t>();
    M23_CHECK(std::is_signed_v<T> ? (i >= static_cast<int64_t>(std::numeric_limits<T>::min()) &&
                                     i <= static_cast<int64_t>(std::numeric_limits<T>::max()))
                                  : i >= 0,
              "{}: {} is out of range", where, i);
    return static_cast<T>(i);
  } else if constexpr (std::is_floating_point_v<T>) {
    M23_CHECK(v.is_number(), "{}: expected a number, got {}", where, v.dump());
    const double d = v.get<double>();
    M23_CHECK(std::isfinite(d) && std::abs(d) <= static_cast<double>(std::numeric_limits<T>::max()),
              "{}: {} is out of range", where, d);
    return static_cast<T>(d);
  } else if constexpr (std::is_same_v<T, std::vector<float>> || std::is_same_v<T, std::vector<double>> ||
                       std::is_same_v<T, std::vector<int64_t>>) {
    M23_CHECK(v.is_array(), "{}: expected an array, got {}", where, v.is_object() ? "an object" : v.dump());
    T out;
    out.reserve(v.size());
    for (size_t i = 0; i < v.size(); ++i)
      out.push_back(json_as<typename T::value_type>(v[i], fmt::format("{}[{}]", where, i)));
    return out;
  } else {
    try {
      return v.get<T>();
    } catch (const json::exception& e) {
      throw Error(fmt::format("{}: {}", where, e.what()));
    }
  }
}

// j[key] as a T (json_as); a missing key, or j not an object, is an error naming `where` and the key.
template <class T>
T json_get(const json& j, const char* key, const std::string& where) {
  M23_CHECK(j.is_object() && j.contains(key), "{}: missing key '{}'", where, key);
  return json_as<T>(j.at(key), fmt::format("{}: key '{}'", where, key));
}

// j[key] as a T when present (json_as), otherwise `fallback`.
template <class T>
T json_or(const json& j, const char* key, const T& fallback, const std::string& where) {
  M23_CHECK(j.is_object(), "{}: expected a JSON object", where);
  return j.contains(key) ? json_get<T>(j, key, where) : fallback;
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
