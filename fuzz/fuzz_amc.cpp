// Acclaim ASF/AMC (geometry/amc.h): an input is "ASF text\n%%%%\nAMC text" (fuzz/harness.h parts).
// Accepted: bones' parents index bones, every AMC frame holds the root's 6 values and each bone's
// DOFs, all finite; the world positions are finite.
#include <cmath>

#include "fuzz/harness.h"
#include "geometry/amc.h"

M23_FUZZ_TARGET({
  std::vector<std::string> p = m23::fuzz::parts(data, size, 2);
  const m23::geometry::Asf asf = m23::geometry::parse_asf(std::move(p[0]), "fuzz.asf");
  for (const auto& bone : asf.bones) {
    M23_FUZZ_REQUIRE(bone.parent >= -1 && bone.parent < static_cast<int>(asf.bones.size()));
    M23_FUZZ_REQUIRE(std::isfinite(bone.length));
  }
  const m23::geometry::Amc amc = m23::geometry::parse_amc(std::move(p[1]), asf, "fuzz.amc");
  M23_FUZZ_REQUIRE(amc.values.size() == static_cast<size_t>(amc.num_frames));
  for (const auto& frame : amc.values) {
    M23_FUZZ_REQUIRE(frame.size() == 1 + asf.bones.size());
    M23_FUZZ_REQUIRE(frame[0].size() == 6);
    for (size_t b = 0; b < asf.bones.size(); ++b)
      M23_FUZZ_REQUIRE(frame[1 + b].size() == asf.bones[b].dofs.size());
    for (const auto& v : frame)
      for (double x : v) M23_FUZZ_REQUIRE(std::isfinite(x));
  }
  if (amc.num_frames * static_cast<int64_t>(asf.bones.size() + 1) <= 200000) {
    const m23::Tensor w = m23::geometry::amc_world_positions(asf, amc);
    for (float v : w.contiguous().to_vector()) M23_FUZZ_REQUIRE(std::isfinite(v));
  }
})
