// A checkpoint's metadata (nn/modules/checkpoint.h, pipeline/trained_model.h): the input is a
// safetensors file, written to a temporary file and read as m23-sample and m23-train --resume read
// one before they build a model: read_checkpoint_info (step, config, extras) and
// read_trainer_config (the trainer's JSON, checked). Accepted: a step >= 0 and a config that writes
// back to the same JSON.
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "fuzz/harness.h"
#include "nn/modules/checkpoint.h"
#include "pipeline/trained_model.h"

namespace {

// One file per process, in memory when /dev/shm exists, removed at exit.
const std::filesystem::path& scratch() {
  static const std::filesystem::path p = [] {
    const std::filesystem::path dir =
        std::filesystem::is_directory("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    return dir / ("m23_fuzz_checkpoint_" + std::to_string(::getpid()) + ".safetensors");
  }();
  static const struct Remove {
    ~Remove() { std::filesystem::remove(scratch()); }
  } remove_at_exit;
  return p;
}

}  // namespace

M23_FUZZ_TARGET({
  {
    std::ofstream f(scratch(), std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  const m23::nn::CheckpointInfo info = m23::nn::read_checkpoint_info(scratch());
  M23_FUZZ_REQUIRE(info.step >= 0);
  const m23::pipeline::TrainerConfig c = m23::pipeline::read_trainer_config(scratch());
  M23_FUZZ_REQUIRE(m23::pipeline::TrainerConfig::from_json(c.to_json()).to_json() == c.to_json());
})
