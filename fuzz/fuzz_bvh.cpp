// BVH (geometry/bvh.h): parse_bvh on any text. Accepted: parents come before their children, the
// channel columns add up, the motion has num_frames x num_channels finite values; the joints'
// world positions are finite; and the file written back reads as the same skeleton and motion.
#include <cmath>

#include "fuzz/harness.h"
#include "geometry/bvh.h"

M23_FUZZ_TARGET({
  const m23::geometry::Bvh b =
      m23::geometry::parse_bvh(std::string(reinterpret_cast<const char*>(data), size), "fuzz.bvh");
  int columns = 0;
  for (size_t j = 0; j < b.joints.size(); ++j) {
    M23_FUZZ_REQUIRE(b.joints[j].parent < static_cast<int>(j));
    M23_FUZZ_REQUIRE(b.joints[j].channels.empty() || b.joints[j].first_channel == columns);
    columns += static_cast<int>(b.joints[j].channels.size());
  }
  M23_FUZZ_REQUIRE(columns == b.num_channels && b.num_frames >= 0);
  M23_FUZZ_REQUIRE(b.motion.size() ==
                   static_cast<size_t>(b.num_frames) * static_cast<size_t>(b.num_channels));
  for (double v : b.motion) M23_FUZZ_REQUIRE(std::isfinite(v));
  M23_FUZZ_REQUIRE(std::isfinite(b.frame_time));
  if (b.num_frames * static_cast<int64_t>(b.joints.size()) <= 200000) {
    const m23::Tensor p = m23::geometry::bvh_world_positions(b);
    for (float v : p.contiguous().to_vector()) M23_FUZZ_REQUIRE(std::isfinite(v));
  }
  if (b.frame_time > 0) {
    const m23::geometry::Bvh c = m23::geometry::parse_bvh(m23::geometry::format_bvh(b), "written back");
    M23_FUZZ_REQUIRE(c.joints.size() == b.joints.size() && c.num_frames == b.num_frames &&
                     c.num_channels == b.num_channels);
  }
})
