#include "pipeline/checkpoint_meta.h"

#include <vector>

#include "nn/modules/checkpoint.h"

namespace m23::pipeline::detail {
namespace {

constexpr const char* kTrainerFormat = "m23-trainer-1";

std::vector<float> floats(const Tensor& t) { return t.contiguous().to_vector(); }

Tensor channel_tensor(const std::vector<float>& v, int64_t channels, const std::string& where) {
  M23_CHECK(v.size() == static_cast<size_t>(channels), "{}: expected {} values, got {}", where, channels,
            v.size());
  return Tensor::from_data({channels}, v.data());
}

}  // namespace

json read_checkpoint_json(const std::filesystem::path& path, const std::string& where, const char* format,
                          const char* kind) {
  const nn::CheckpointInfo info = nn::read_checkpoint_info(path);
  json j;
  try {
    j = json::parse(info.config);
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: the config metadata is not JSON: {}", where, e.what()));
  }
  M23_CHECK(j.is_object(), "{}: the config metadata is not a JSON object", where);
  const std::string got =
      j.contains("format") && j["format"].is_string() ? j["format"].get<std::string>() : "";
  M23_CHECK(got == format, "{}: not an m23 {} checkpoint (format '{}')", where, kind, got);
  return j;
}

TrainerMeta read_trainer_meta(const std::filesystem::path& path) {
  const std::string where = fmt::format("checkpoint {}", path.string());
  const json j = read_checkpoint_json(path, where, kTrainerFormat, "trainer");
  TrainerMeta m;
  m.cfg = TrainerConfig::from_json(json_get<json>(j, "trainer", where).dump());
  m.vocab = text::Vocabulary::from_text(json_get<std::string>(j, "vocabulary", where), where + " vocabulary");
  const int64_t C = stage_channels(m.cfg.stage);
  m.stats.mean =
      channel_tensor(json_get<std::vector<float>>(j, "channel_mean", where), C, where + ": channel_mean");
  m.stats.std =
      channel_tensor(json_get<std::vector<float>>(j, "channel_std", where), C, where + ": channel_std");
  m.exported = json_or<bool>(j, "exported", false, where);
  m.raw = j;
  return m;
}

json trainer_meta(const TrainerConfig& cfg, const text::Vocabulary& vocab, const ChannelStats& stats,
                  const std::string& denoiser) {
  return {{"format", kTrainerFormat},         {"trainer", json::parse(cfg.to_json())},
          {"vocabulary", vocab.to_text()},    {"channel_mean", floats(stats.mean)},
          {"channel_std", floats(stats.std)}, {"denoiser", denoiser}};
}

}  // namespace m23::pipeline::detail
