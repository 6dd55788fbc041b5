#pragma once
// A results table in the layout of the paper's Table 1 (SPEC §8): methods × the seven HumanML3D
// metrics × per-replication values, with free-form metadata (model sizes, steps, wall time, ...).
// Written as JSON (the values plus their mean, std and 95% interval, which reading ignores and
// recomputes) and as a Markdown table ("0.611 ± 0.007" cells, "–" for an absent metric). The JSON
// reads back, so runs can be merged.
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
};
// In the paper's column order.
inline constexpr std::array<MetricInfo, 7> kMetrics = {{
    {"top1", "R-Precision Top-1 ↑"},
    {"top2", "Top-2 ↑"},
    {"top3", "Top-3 ↑"},
    {"fid", "FID ↓"},
    {"mm_dist", "MM Dist ↓"},
    {"diversity", "Diversity →"},
    {"multimodality", "MultiModality ↑"},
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

// The Markdown table: a header row, the alignment row, one row per method, each line ending in
// "\n". A cell is the mean and interval with `decimals` decimals ("0.611 ± 0.007"), only the mean
// for a single replication, "–" for an absent metric.
std::string to_markdown(const ResultsTable& table, int decimals = 3);

// Merges `other` into `into`: replications of a method (same name) and metric are appended, new
// methods are appended; a method's metadata keys from `other` are added where `into` lacks them,
// as are the table's.
void merge_results(ResultsTable& into, const ResultsTable& other);

}  // namespace m23::eval
