#pragma once
// A results table in the layout of the paper's Table 1 (SPEC §8): methods × the seven HumanML3D
// metrics (and the physics metrics of eval/physics.h) × per-replication values, with free-form
// metadata (model sizes, steps, wall time, ...). Written as JSON (the values plus their mean, std
// and 95% interval, which reading ignores and recomputes) and as Markdown ("0.611 ± 0.007" cells,
// "–" for an absent metric; the physics columns as a second table). The JSON reads back, so runs
// can be merged.
//
// JSON layout:
//   {"format": "m23-eval-results", "version": 1, "metadata": {...},
//    "methods": [{"name": "MDM", "note": "...", "metadata": {...},
//                 "metrics": {"top1": {"values": [..], "mean": m, "std": s, "interval": i, "reps": n},
//                             ...}}]}
#include <array>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "eval/metrics.h"

namespace m23::eval {

struct MetricInfo {
  std::string_view key;     // the JSON key
  std::string_view header;  // the Markdown column
  int table = 0;            // 0: the HumanML3D table; 1: the physics table (eval/physics.h)
};
// The paper's seven in its column order, then the physics metrics of eval/physics.h (skating and
// floating shares, penetration and floating in m, jerk in m/s³, bone-length std/mean, the first
// frame's feet height in m). ↓ lower is better, ↑ higher, → closer to the real motions.
inline constexpr std::array<MetricInfo, 17> kMetrics = {{
    {"top1", "R-Precision Top-1 ↑", 0},
    {"top2", "Top-2 ↑", 0},
    {"top3", "Top-3 ↑", 0},
    {"fid", "FID ↓", 0},
    {"mm_dist", "MM Dist ↓", 0},
    {"diversity", "Diversity →", 0},
    {"multimodality", "MultiModality ↑", 0},
    {"skating", "Foot skating ↓", 1},
    {"penetration", "Penetration (m) ↓", 1},
    {"floating", "Floating (m) →", 1},
    {"floating_share", "Floating share →", 1},
    {"jerk", "Jerk (m/s³) →", 1},
    {"bone_cv", "Bone-length CV ↓", 1},
    {"bone_cv_max", "Bone-length CV max ↓", 1},
    {"first_feet_height", "First-frame feet (m) →", 1},
    {"backward", "Backward locomotion →", 1},
    {"mirrored", "Mirrored body →", 1},
}};
// Error if `key` is not one of kMetrics.
void check_metric_key(std::string_view key);

struct MethodResult {
  std::string name;
  std::string note;  // optional; shown as "name (note)"
  // metric key -> per-replication values; an absent key is an absent metric
  std::map<std::string, std::vector<double>> values;
  nlohmann::json metadata = nlohmann::json::object();

  // Appends one replication's value of `key`.
  void add(std::string_view key, double value);
};

struct ResultsTable {
  std::vector<MethodResult> methods;
  nlohmann::json metadata = nlohmann::json::object();

  // The method named `name`, appended (empty) if there is none.
  MethodResult& method(const std::string& name);
};

nlohmann::json to_json(const ResultsTable& table);
// Errors name the method and metric that are malformed.
ResultsTable results_from_json(const nlohmann::json& j);

void write_results_json(const ResultsTable& table, const std::string& path);
ResultsTable read_results_json(const std::string& path);

// The Markdown table of the table-0 metrics: a header row, the alignment row, one row per method,
// each line ending in "\n". A cell is the mean and interval with `decimals` decimals
// ("0.611 ± 0.007"), only the mean for a single replication, "–" for an absent metric. When some
// method has a table-1 (physics) metric, a blank line and a second table of the same form with
// those columns follow.
std::string to_markdown(const ResultsTable& table, int decimals = 3);

// Merges `other` into `into`: replications of a method (same name) and metric are appended, new
// methods are appended; a method's metadata keys from `other` are added where `into` lacks them,
// as are the table's.
void merge_results(ResultsTable& into, const ResultsTable& other);

}  // namespace m23::eval
