#include "pipeline/stage.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <array>
#include <utility>

#include "tensor/error.h"

namespace m23::pipeline {
namespace {

constexpr std::array<std::pair<Stage, const char*>, 5> kStages = {{{Stage::TwoD, "2d"},
                                                                   {Stage::MultiView, "mv"},
                                                                   {Stage::All, "all"},
                                                                   {Stage::Mdm3d, "mdm3d"},
                                                                   {Stage::Evaluator, "evaluator"}}};

}  // namespace

const char* to_string(Stage stage) {
  for (const auto& [s, name] : kStages)
    if (s == stage) return name;
  throw Error(fmt::format("stage {}: not a stage", static_cast<int>(stage)));
}

Stage parse_stage(std::string_view name) {
  for (const auto& [s, n] : kStages)
    if (name == n) return s;
  throw Error(fmt::format("unknown stage '{}' (known: {})", name, fmt::join(stage_names(), ", ")));
}

std::vector<std::string> stage_names() {
  std::vector<std::string> out;
  for (const auto& [s, name] : kStages) out.emplace_back(name);
  return out;
}

bool trains_denoiser(Stage stage) {
  return stage == Stage::TwoD || stage == Stage::MultiView || stage == Stage::Mdm3d;
}

}  // namespace m23::pipeline
