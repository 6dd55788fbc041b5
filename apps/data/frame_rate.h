#pragma once
// The frame rate a joints .npy is at. A .npy holds no rate, so m23 keeps it beside the file, in
// NAME.json's "fps" (m23-sample writes it with every sample, and m23-data's joint writers write
// it too), and the tools that read joints take it from there:
//   - a sidecar and no --fps: the sidecar's rate;
//   - a sidecar and --fps: they must agree (else an error: the motion would play or be
//     differentiated at the wrong rate, as m23-sample's 30 fps samples did at the tools' 20);
//   - no sidecar: --fps, or HumanML3D's 20 fps when it is not given.
#include <cmath>
#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "tensor/error.h"
#include "tensor/io_common.h"

namespace m23::data_cli {

inline constexpr double kDefaultJointsFps = 20.0;  // HumanML3D's

inline std::filesystem::path fps_sidecar(const std::filesystem::path& npy) {
  std::filesystem::path p = npy;
  return p.replace_extension(".json");
}

// The rate of `npy` as the rules above give it; `cmd` names the command in errors.
inline double joints_fps(const std::string& npy, std::optional<double> flag, const char* cmd) {
  const std::filesystem::path side = fps_sidecar(npy);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(side, ec)) return flag.value_or(kDefaultJointsFps);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_text_file_bounded(side, cmd, 64u << 20));
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: {}: the sidecar of {} is not JSON ({})", cmd, side.string(), npy, e.what()));
  }
  if (!j.is_object() || !j.contains("fps")) return flag.value_or(kDefaultJointsFps);
  M23_CHECK(j["fps"].is_number() && std::isfinite(j["fps"].get<double>()) && j["fps"].get<double>() > 0,
            "{}: {}: 'fps' must be a number > 0, got {}", cmd, side.string(), j["fps"].dump());
  const double fps = j["fps"].get<double>();
  M23_CHECK(!flag || std::abs(*flag - fps) <= 1e-6 * fps,
            "{}: {} is at {:g} fps ({} says so), --fps says {:g}: drop --fps, or resample the motion first",
            cmd, npy, fps, side.string(), *flag);
  return fps;
}

// Writes NAME.json {"fps": fps, "written_by": cmd} beside a joints .npy that a tool wrote.
inline void write_fps_sidecar(const std::string& npy, double fps, const char* cmd) {
  const nlohmann::json j = {{"fps", fps}, {"written_by", std::string("m23-data ") + cmd}};
  write_text_atomic(fps_sidecar(npy), j.dump(2) + "\n", cmd);
}

}  // namespace m23::data_cli
