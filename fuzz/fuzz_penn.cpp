// Penn Action's layout (geometry/keypoints.h PennAction): an input is
// "keypoints.npy\n%%%%\nvisibility.npy\n%%%%\nclips.tsv" (fuzz/harness.h parts). Accepted: every
// clip's frames lie inside the arrays, and each clip maps to SMPL-22 keypoints (both side
// conventions) with finite positions and confidences in [0, 1].
#include <cmath>

#include "fuzz/harness.h"
#include "geometry/keypoints.h"
#include "tensor/io_npy.h"

M23_FUZZ_TARGET({
  std::vector<std::string> p = m23::fuzz::parts(data, size, 3);
  const auto bytes = [](const std::string& s) {
    return std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(s.data()), s.size());
  };
  const m23::HostArray kp = m23::decode_npy(bytes(p[0]), "keypoints.npy");
  const m23::HostArray vis = m23::decode_npy(bytes(p[1]), "visibility.npy");
  const m23::geometry::PennAction penn(kp, vis, std::move(p[2]), "penn_action");
  for (size_t i = 0; i < penn.clips().size() && i < 8; ++i) {
    const auto& c = penn.clips()[i];
    M23_FUZZ_REQUIRE(c.first_frame >= 0 && c.num_frames >= 1 && c.first_frame + c.num_frames <= kp.shape[0]);
    for (bool anatomical : {true, false}) {
      const m23::geometry::KeypointClip clip = penn.clip(i, anatomical);
      M23_FUZZ_REQUIRE(clip.xy.size(0) == c.num_frames);
      try {
        const m23::geometry::Smpl22Keypoints s = m23::geometry::to_smpl22(clip);
        for (float v : s.xy.contiguous().to_vector()) M23_FUZZ_REQUIRE(std::isfinite(v));
        for (float v : s.confidence.contiguous().to_vector()) M23_FUZZ_REQUIRE(v >= 0 && v <= 1);
      } catch (const m23::Error&) {
        // to_smpl22 refuses non-finite keypoints: the arrays' values are not the table's to check.
      }
    }
  }
})
