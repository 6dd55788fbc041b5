#include "tensor/io_common.h"
#include "eval/report.h"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "tensor/error.h"

namespace m23::eval {

namespace {

constexpr const char* kFormat = "m23-eval-results";
constexpr int kVersion = 1;

std::string escape_cell(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '|') out += '\\';
    out += (c == '\n' || c == '\r') ? ' ' : c;
  }
  return out;
}

}  // namespace

void check_metric_key(std::string_view key) {
  for (const auto& m : kMetrics)
    if (m.key == key) return;
  std::string known;
  for (const auto& m : kMetrics) known += fmt::format("{}{}", known.empty() ? "" : ", ", m.key);
  throw Error(fmt::format("results: unknown metric '{}' (known: {})", key, known));
}

void MethodResult::add(std::string_view key, double value) {
  check_metric_key(key);
  M23_CHECK(std::isfinite(value), "results: method '{}', metric '{}': a non-finite value {}", name, key,
            value);
  values[std::string(key)].push_back(value);
}

MethodResult& ResultsTable::method(const std::string& name) {
  for (auto& m : methods)
    if (m.name == name) return m;
  methods.push_back(MethodResult{name, {}, {}, nlohmann::json::object()});
  return methods.back();
}

nlohmann::json to_json(const ResultsTable& table) {
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["metadata"] = table.metadata;
  j["methods"] = nlohmann::json::array();
  for (const auto& m : table.methods) {
    nlohmann::json jm;
    jm["name"] = m.name;
    jm["note"] = m.note;
    jm["metadata"] = m.metadata;
    jm["metrics"] = nlohmann::json::object();
    for (const auto& [key, v] : m.values) check_metric_key(key);  // nothing is left out silently
    for (const auto& info : kMetrics) {
      const auto it = m.values.find(std::string(info.key));
      if (it == m.values.end()) continue;
      const Summary s = summarize(it->second);
      jm["metrics"][it->first] = {{"values", it->second},
                                  {"mean", s.mean},
                                  {"std", s.std},
                                  {"interval", s.interval},
                                  {"reps", s.reps}};
    }
    j["methods"].push_back(std::move(jm));
  }
  return j;
}

ResultsTable results_from_json(const nlohmann::json& j) {
  M23_CHECK(j.is_object(), "results: the JSON is not an object");
  M23_CHECK(j.contains("format") && j["format"].is_string() && j["format"].get<std::string>() == kFormat,
            "results: not an m23 results file (\"format\" must be \"{}\")", kFormat);
  M23_CHECK(j.contains("version") && j["version"].is_number_integer() && j["version"].get<int>() == kVersion,
            "results: unsupported version (this reader knows version {})", kVersion);
  ResultsTable t;
  if (j.contains("metadata")) {
    M23_CHECK(j["metadata"].is_object(), "results: \"metadata\" must be an object");
    t.metadata = j["metadata"];
  }
  M23_CHECK(j.contains("methods") && j["methods"].is_array(), "results: \"methods\" must be an array");
  size_t index = 0;
  for (const auto& jm : j["methods"]) {
    M23_CHECK(jm.is_object(), "results: methods[{}] is not an object", index);
    M23_CHECK(jm.contains("name") && jm["name"].is_string(), "results: methods[{}] has no string \"name\"",
              index);
    MethodResult m;
    m.name = jm["name"].get<std::string>();
    for (const auto& other : t.methods)
      M23_CHECK(other.name != m.name, "results: method '{}' appears twice", m.name);
    if (jm.contains("note")) {
      M23_CHECK(jm["note"].is_string(), "results: method '{}': \"note\" must be a string", m.name);
      m.note = jm["note"].get<std::string>();
    }
    if (jm.contains("metadata")) {
      M23_CHECK(jm["metadata"].is_object(), "results: method '{}': \"metadata\" must be an object", m.name);
      m.metadata = jm["metadata"];
    }
    if (jm.contains("metrics")) {
      M23_CHECK(jm["metrics"].is_object(), "results: method '{}': \"metrics\" must be an object", m.name);
      for (const auto& [key, jv] : jm["metrics"].items()) {
        try {
          check_metric_key(key);
        } catch (const Error& e) {
          throw Error(fmt::format("method '{}': {}", m.name, e.what()));
        }
        M23_CHECK(jv.is_object() && jv.contains("values") && jv["values"].is_array() && !jv["values"].empty(),
                  "results: method '{}', metric '{}': \"values\" must be a non-empty array", m.name, key);
        std::vector<double>& vals = m.values[key];
        for (const auto& x : jv["values"]) {
          M23_CHECK(x.is_number(), "results: method '{}', metric '{}': a value is not a number ({})", m.name,
                    key, x.dump());
          vals.push_back(x.get<double>());
        }
      }
    }
    t.methods.push_back(std::move(m));
    ++index;
  }
  return t;
}

void write_results_json(const ResultsTable& table, const std::string& path) {
  const nlohmann::json j = to_json(table);
  std::ofstream f(path);
  M23_CHECK(f.good(), "results: cannot open '{}' for writing", path);
  f << j.dump(2) << "\n";
  f.close();
  M23_CHECK(f.good(), "results: writing '{}' failed", path);
}

ResultsTable read_results_json(const std::string& path) {
  const std::string text = read_text_file_bounded(path, "results");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("results: '{}' is not valid JSON: {}", path, e.what()));
  }
  try {
    return results_from_json(j);
  } catch (const Error& e) {
    throw Error(fmt::format("{} (in '{}')", e.what(), path));
  }
}

namespace {

// One Markdown table of the metrics of kMetrics' table `group`.
std::string markdown_table(const ResultsTable& table, int group, int decimals) {
  std::string out = "| Method |";
  size_t columns = 0;
  for (const auto& info : kMetrics)
    if (info.table == group) {
      out += fmt::format(" {} |", info.header);
      ++columns;
    }
  out += "\n|:---|";
  for (size_t i = 0; i < columns; ++i) out += ":---:|";
  out += "\n";
  for (const auto& m : table.methods) {
    const std::string name = m.note.empty() ? m.name : fmt::format("{} ({})", m.name, m.note);
    out += fmt::format("| {} |", escape_cell(name));
    for (const auto& info : kMetrics) {
      if (info.table != group) continue;
      const auto it = m.values.find(std::string(info.key));
      if (it == m.values.end() || it->second.empty()) {
        out += " – |";
        continue;
      }
      const Summary s = summarize(it->second);
      if (s.reps == 1)
        out += fmt::format(" {:.{}f} |", s.mean, decimals);
      else
        out += fmt::format(" {:.{}f} ± {:.{}f} |", s.mean, decimals, s.interval, decimals);
    }
    out += "\n";
  }
  return out;
}

}  // namespace

std::string to_markdown(const ResultsTable& table, int decimals) {
  M23_CHECK(decimals >= 0 && decimals <= 12, "to_markdown: decimals {} must be in [0, 12]", decimals);
  std::string out = markdown_table(table, 0, decimals);
  bool physics = false;
  for (const auto& m : table.methods)
    for (const auto& info : kMetrics)
      if (info.table == 1 && m.values.count(std::string(info.key))) physics = true;
  if (physics) {
    out += "\n";
    out += markdown_table(table, 1, decimals);
  }
  return out;
}

void merge_results(ResultsTable& into, const ResultsTable& other) {
  for (const auto& [k, v] : other.metadata.items())
    if (!into.metadata.contains(k)) into.metadata[k] = v;
  for (const auto& m : other.methods) {
    MethodResult& dst = into.method(m.name);
    if (dst.note.empty()) dst.note = m.note;
    for (const auto& [k, v] : m.metadata.items())
      if (!dst.metadata.contains(k)) dst.metadata[k] = v;
    for (const auto& [key, vals] : m.values) {
      check_metric_key(key);
      auto& d = dst.values[key];
      d.insert(d.end(), vals.begin(), vals.end());
    }
  }
}

}  // namespace m23::eval
