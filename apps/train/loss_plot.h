#pragma once
// The loss curve of a run as a PNG: loss (log scale) against step, the raw values and a moving
// average, on a grid of decades; labelled axes (each decade's value, round steps), the step range
// and row count in the title. The CSV log beside it has the numbers.
#include <cstdint>
#include <filesystem>
#include <vector>

namespace m23::apps {

// steps and losses of the same length (>= 1; non-positive losses are skipped); written atomically.
void write_loss_plot(const std::filesystem::path& path, const std::vector<int64_t>& steps,
                     const std::vector<double>& losses, int width = 640, int height = 360);

}  // namespace m23::apps
