#pragma once
// Helpers of the dataset tests: small synthetic clips (a walking skeleton with HumanML3D's bone
// lengths, 2D keypoints with known values); exact tensor comparison is tests/test_util.h's same_values.
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "data/layout.h"
#include "geometry/humanml3d.h"
#include "geometry/kinematics.h"
#include "geometry/skeleton.h"
#include "tests/test_geometry_formats_util.h"

namespace m23::testing {

// F frames of walking at `fps`: the root advances 0.02·20/fps m per frame along its facing, which
// turns by yaw_rate rad per second; legs and arms swing. Frame 0 faces +z; the floor is at y = 0.
inline m23::geometry::Positions walking_clip(int64_t frames, double fps = 20, double yaw_rate = 0.3,
                                             double phase0 = 0) {
  using namespace m23::geometry;
  Rotations q(frames, 22, quat_identity());
  std::vector<Vec3> root(static_cast<size_t>(frames));
  Vec3 xz = Vec3::Zero();
  const auto rx = [](double a) { return Quat(std::cos(a / 2), std::sin(a / 2), 0, 0); };
  for (int64_t t = 0; t < frames; ++t) {
    const double s = static_cast<double>(t) / fps;
    const double yaw = yaw_rate * s, phase = phase0 + 5.0 * s;
    q(t, 0) = quat_about_y(yaw);
    q(t, 4) = rx(-0.4 * std::sin(phase));
    q(t, 5) = rx(0.4 * std::sin(phase));
    q(t, 7) = rx(0.3 * (1 + std::sin(phase)));
    q(t, 8) = rx(0.3 * (1 - std::sin(phase)));
    q(t, 18) = rx(0.3 * std::sin(phase));
    q(t, 19) = rx(-0.3 * std::sin(phase));
    root[static_cast<size_t>(t)] = xz + Vec3(0, 0.9 + 0.02 * std::cos(2 * phase), 0);
    xz += (0.4 / fps) * Vec3(std::sin(yaw), 0, std::cos(yaw));
  }
  Positions p = forward_kinematics(q, root, humanml3d_reference_offsets());
  put_on_floor(p);
  return p;
}

inline m23::data::Clip3D clip3d(const std::string& name, int64_t frames, double fps = 20,
                                std::vector<m23::data::Caption> captions = {}) {
  m23::data::Clip3D c;
  c.name = name;
  c.joints = walking_clip(frames, fps, 0.3, static_cast<double>(name.size()));
  c.fps = fps;
  c.captions = std::move(captions);
  return c;
}

// A penn13 clip whose keypoint (f, j) is (100 + f + seed, 200 + 10 j), confidence (j % 5) / 4.
inline m23::data::Clip2D clip2d(const std::string& name, int64_t frames, float seed,
                                std::vector<m23::data::Caption> captions = {}) {
  std::vector<float> xy, conf;
  for (int64_t f = 0; f < frames; ++f)
    for (int j = 0; j < 13; ++j) {
      xy.push_back(100.0f + static_cast<float>(f) + seed);
      xy.push_back(200.0f + 10.0f * static_cast<float>(j));
      conf.push_back(static_cast<float>(j % 5) / 4.0f);
    }
  m23::data::Clip2D c;
  c.name = name;
  c.keypoints = {m23::geometry::KeypointSet::Penn13, m23::Tensor::from_vector({frames, 13, 2}, xy),
                 m23::Tensor::from_vector({frames, 13}, conf), 30};
  c.captions = std::move(captions);
  return c;
}

}  // namespace m23::testing
