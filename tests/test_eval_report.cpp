// eval/report: the results table's JSON round trip (through a file), its Markdown (an exact
// string), merging runs, and the errors on malformed files.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <unistd.h>

#include "eval/report.h"
#include "tensor/error.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::eval;
using m23::testing::error_of;

namespace {

ResultsTable small_table() {
  ResultsTable t;
  t.metadata = {{"evaluator", "t2m"}, {"replications", 2}};
  MethodResult& real = t.method("Real");
  real.add("top1", 0.5);
  real.add("top1", 0.6);
  real.add("fid", 0.002);
  MethodResult& ours = t.method("Motion-2-to-3");
  ours.note = "ours, 50 steps";
  ours.metadata = {{"parameters", 17900000}, {"wall_time_s", 812.5}};
  ours.add("top3", 0.611);
  ours.add("top3", 0.611);
  ours.add("diversity", 9.0);
  ours.add("diversity", 10.0);
  return t;
}

std::filesystem::path temp_file(const std::string& name) {
  return std::filesystem::temp_directory_path() / fmt::format("m23_eval_{}_{}", ::getpid(), name);
}

}  // namespace

TEST_CASE("report: Markdown in the paper's layout") {
  const std::string expected =
      "| Method | R-Precision Top-1 ↑ | Top-2 ↑ | Top-3 ↑ | FID ↓ | MM Dist ↓ | Diversity → | MultiModality "
      "↑ |\n"
      "|:---|:---:|:---:|:---:|:---:|:---:|:---:|:---:|\n"
      "| Real | 0.550 ± 0.069 | – | – | 0.002 | – | – | – |\n"
      "| Motion-2-to-3 (ours, 50 steps) | – | – | 0.611 ± 0.000 | – | – | 9.500 ± 0.693 | – |\n";
  CHECK(to_markdown(small_table()) == expected);
  ResultsTable piped;
  piped.method("a|b").add("mm_dist", 2.9744);
  CHECK(to_markdown(piped, 2).find("| a\\|b | – | – | – | – | 2.97 | – | – |\n") != std::string::npos);
}

TEST_CASE("report: the physics metrics as a second Markdown table, only when a method has one") {
  ResultsTable t = small_table();
  const std::string hml = to_markdown(t);
  t.method("Motion-2-to-3").add("skating", 0.25);
  t.method("Motion-2-to-3").add("skating", 0.35);
  t.method("Real").add("jerk", 12.5);
  t.method("Real").add("first_feet_height", -0.012);
  const std::string expected =
      hml +
      "\n| Method | Foot skating ↓ | Penetration (m) ↓ | Floating (m) → | Floating share → | Jerk (m/s³) → | "
      "Bone-length CV ↓ | Bone-length CV max ↓ | First-frame feet (m) → | Backward locomotion → | Mirrored "
      "body → |\n"
      "|:---|:---:|:---:|:---:|:---:|:---:|:---:|:---:|:---:|:---:|:---:|\n"
      "| Real | – | – | – | – | 12.500 | – | – | -0.012 | – | – |\n"
      "| Motion-2-to-3 (ours, 50 steps) | 0.300 ± 0.069 | – | – | – | – | – | – | – | – | – |\n";
  CHECK(to_markdown(t) == expected);
  // The JSON carries them and reads them back.
  const ResultsTable back = results_from_json(to_json(t));
  CHECK(back.methods[1].values.at("skating") == std::vector<double>{0.25, 0.35});
  CHECK(back.methods[0].values.at("first_feet_height") == std::vector<double>{-0.012});
}

TEST_CASE("report: JSON round trip through a file") {
  const ResultsTable t = small_table();
  const auto path = temp_file("roundtrip.json");
  write_results_json(t, path.string());
  const ResultsTable back = read_results_json(path.string());
  std::filesystem::remove(path);
  CHECK(back.metadata == t.metadata);
  REQUIRE(back.methods.size() == 2);
  for (size_t i = 0; i < 2; ++i) {
    CHECK(back.methods[i].name == t.methods[i].name);
    CHECK(back.methods[i].note == t.methods[i].note);
    CHECK(back.methods[i].metadata == t.methods[i].metadata);
    CHECK(back.methods[i].values == t.methods[i].values);
  }
  const nlohmann::json j = to_json(t);
  const auto& div = j["methods"][1]["metrics"]["diversity"];
  CHECK(div["mean"].get<double>() == doctest::Approx(9.5));
  CHECK(div["std"].get<double>() == doctest::Approx(0.5));
  CHECK(div["interval"].get<double>() == doctest::Approx(1.96 * 0.5 / std::sqrt(2.0)));
  CHECK(div["reps"].get<int>() == 2);
  CHECK(to_markdown(back) == to_markdown(t));
}

TEST_CASE("report: merging runs appends replications and methods") {
  ResultsTable a = small_table(), b;
  b.metadata = {{"evaluator", "other"}, {"host", "x"}};
  b.method("Real").add("top1", 0.7);
  b.method("MDM").add("fid", 0.544);
  merge_results(a, b);
  CHECK(a.metadata["evaluator"] == "t2m");
  CHECK(a.metadata["host"] == "x");
  CHECK(a.method("Real").values["top1"] == std::vector<double>{0.5, 0.6, 0.7});
  REQUIRE(a.methods.size() == 3);
  CHECK(a.methods[2].name == "MDM");
}

TEST_CASE("report: errors on malformed input") {
  CHECK(error_of([] {
          MethodResult m;
          m.add("fidd", 1.0);
        }).find("unknown metric 'fidd'") != std::string::npos);
  CHECK(error_of([] {
          MethodResult m;
          m.add("fid", NAN);
        }).find("non-finite") != std::string::npos);

  ResultsTable direct = small_table();
  direct.methods[0].values["recall"] = {0.1};  // bypassing add(): to_json still refuses it
  CHECK(error_of([&] { to_json(direct); }).find("unknown metric 'recall'") != std::string::npos);

  nlohmann::json good = to_json(small_table());
  auto bad = good;
  bad["format"] = "something";
  CHECK(error_of([&] { results_from_json(bad); }).find("not an m23 results file") != std::string::npos);
  bad = good;
  bad["methods"][0]["metrics"]["top1"]["values"] = nlohmann::json::array();
  CHECK(error_of([&] { results_from_json(bad); }).find("method 'Real', metric 'top1'") != std::string::npos);
  bad = good;
  bad["methods"][0]["metrics"]["top1"]["values"][1] = "high";
  CHECK(error_of([&] { results_from_json(bad); }).find("not a number") != std::string::npos);
  bad = good;
  bad["methods"][1]["metrics"]["recall"] = good["methods"][1]["metrics"]["top3"];
  CHECK(error_of([&] { results_from_json(bad); }).find("unknown metric 'recall'") != std::string::npos);
  bad = good;
  bad["methods"][1]["name"] = "Real";
  CHECK(error_of([&] { results_from_json(bad); }).find("appears twice") != std::string::npos);
  bad = good;
  bad.erase("methods");
  CHECK(error_of([&] { results_from_json(bad); }).find("\"methods\"") != std::string::npos);

  const auto path = temp_file("broken.json");
  {
    std::ofstream f(path);
    f << "{\"format\": \"m23-eval-results\", ";
  }
  const std::string e = error_of([&] { read_results_json(path.string()); });
  std::filesystem::remove(path);
  CHECK(e.find("not valid JSON") != std::string::npos);
  CHECK(e.find("broken.json") != std::string::npos);
  CHECK(error_of([] { read_results_json("/nonexistent/m23.json"); }).find("cannot open") !=
        std::string::npos);
}
