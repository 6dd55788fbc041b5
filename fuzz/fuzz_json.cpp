// The JSON files m23 reads. The first byte of the input picks the reader, the rest is the file:
//   0  a trainer config (pipeline/stage.h TrainerConfig::from_json: a checkpoint's "trainer")
//   1  an evaluator config (pipeline/evaluator.h EvaluatorConfig::from_json)
//   2  a camera set (geometry/camera.h cameras_from_json: cameras.json of a multi-view sample)
//   3  a results table (eval/report.h results_from_json: m23-eval's -o file, merged into)
//   4  a 2D dataset's meta.json (data/layout.h parse_meta2d)
// Accepted: finite camera values with distance > 0, a positive fps, and a config that writes back
// to JSON that reads as the same config.
#include <nlohmann/json.hpp>

#include <cmath>

#include "data/layout.h"
#include "eval/report.h"
#include "fuzz/harness.h"
#include "geometry/camera.h"
#include "pipeline/evaluator.h"
#include "pipeline/stage.h"

M23_FUZZ_TARGET({
  if (size == 0) return 0;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  switch (data[0] % 5) {
    case 0: {
      const m23::pipeline::TrainerConfig c = m23::pipeline::TrainerConfig::from_json(text);
      M23_FUZZ_REQUIRE(m23::pipeline::TrainerConfig::from_json(c.to_json()).to_json() == c.to_json());
      break;
    }
    case 1: {
      const m23::pipeline::EvaluatorConfig c = m23::pipeline::EvaluatorConfig::from_json(text);
      M23_FUZZ_REQUIRE(m23::pipeline::EvaluatorConfig::from_json(c.to_json()).to_json() == c.to_json());
      break;
    }
    case 2: {
      const m23::geometry::CameraSet s = m23::geometry::cameras_from_json(text, "cameras.json");
      M23_FUZZ_REQUIRE(s.size() >= 1);
      for (const auto& cam : s.cameras) {
        M23_FUZZ_REQUIRE(std::isfinite(cam.azimuth()) && std::isfinite(cam.elevation()));
        M23_FUZZ_REQUIRE(std::isfinite(cam.distance()) && cam.distance() > 0);
        M23_FUZZ_REQUIRE(cam.position().allFinite());
      }
      break;
    }
    case 3: {
      nlohmann::json j;
      try {
        j = nlohmann::json::parse(text);
      } catch (const nlohmann::json::exception&) {
        return 0;  // not JSON: read_results_json says so before results_from_json sees it
      }
      const m23::eval::ResultsTable t = m23::eval::results_from_json(j);
      (void)m23::eval::to_markdown(t);
      M23_FUZZ_REQUIRE(m23::eval::to_json(m23::eval::results_from_json(m23::eval::to_json(t))) ==
                       m23::eval::to_json(t));
      break;
    }
    case 4: {
      const m23::data::Meta2D m = m23::data::parse_meta2d(text, "meta.json");
      M23_FUZZ_REQUIRE(std::isfinite(m.fps) && m.fps > 0);
      break;
    }
  }
})
