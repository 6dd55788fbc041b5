#pragma once
// BVH motion files (Biovision hierarchy): any hierarchy, any channel order, End Sites, several
// roots. Read: HIERARCHY (ROOT / JOINT / End Site blocks with OFFSET and CHANNELS), then MOTION,
// "Frames: N", "Frame Time: t" and N lines of numbers, one line per frame. Every malformed file
// (truncated, wrong number of values on a frame line, unknown keyword, bad number, missing brace)
// is an m23::Error "read_bvh: <file>:<line>: <problem>".
//
// Conventions (those of Blender's importer, and what the Bandai-Namco files need, see
// ../shared/data/README.md):
//   - rotation channels are degrees, applied in the listed order with column vectors: channels
//     "Zrotation Xrotation Yrotation" give the local rotation R = Rz · Rx · Ry;
//   - position channels *replace* the matching OFFSET component (they are the local translation;
//     below the Bandai Hips they equal the OFFSET, so adding them would double the bones);
//   - world = parent_world · [R | t]; a joint's position is the origin of its frame.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/tensor.h"

namespace m23::geometry {

enum class BvhChannel : uint8_t { Xposition, Yposition, Zposition, Xrotation, Yrotation, Zrotation };
const char* bvh_channel_name(BvhChannel c);

struct BvhJoint {
  std::string name;  // End Sites are named "<parent name>_End"
  int parent = -1;   // index into Bvh::joints, -1 for a root
  bool end_site = false;
  std::array<double, 3> offset{0, 0, 0};
  std::vector<BvhChannel> channels;  // empty for End Sites
  int first_channel = 0;             // column of channels[0] in a motion row
};

struct Bvh {
  std::vector<BvhJoint> joints;  // file order: every parent comes before its children
  int num_channels = 0;          // values per frame (sum of the joints' channel counts)
  int64_t num_frames = 0;
  double frame_time = 0;       // seconds per frame
  std::vector<double> motion;  // (num_frames, num_channels), row-major, as in the file

  double fps() const { return frame_time > 0 ? 1.0 / frame_time : 0.0; }
  // Index of the joint called `name`, or -1.
  int find(std::string_view name) const;
  std::vector<std::string> joint_names() const;
};

// The deepest joint nesting read_bvh accepts (a body is ~10 deep; motion-capture rigs with fingers
// ~20): deeper is refused as the error it is, not parsed into a stack overflow.
inline constexpr int kMaxBvhDepth = 256;
// The largest magnitude of an OFFSET or channel value read_bvh accepts: 1e9 (a kilometre-scale
// position in millimetres is 1e6; an angle of a million turns 3.6e8 degrees). Beyond it the joints'
// positions lose all precision or overflow to inf and NaN.
inline constexpr double kMaxBvhValue = 1e9;

// Reads a BVH file. `source` names the text in errors.
Bvh read_bvh(const std::filesystem::path& path);
Bvh parse_bvh(std::string text, std::string source = "<memory>");

// The BVH text of `bvh` (checked: parents before children, channel columns consistent, motion of
// num_frames × num_channels finite values); numbers with 9 significant digits, so that reading it
// back gives the same motion to ~1e-8 relative.
std::string format_bvh(const Bvh& bvh);
// Writes format_bvh(bvh) atomically (nothing is written on error).
void write_bvh(const std::filesystem::path& path, const Bvh& bvh);

// Forward kinematics: world positions of every joint (End Sites included) in every frame,
// (num_frames, joints.size(), 3), in the file's units.
Tensor bvh_world_positions(const Bvh& bvh);

}  // namespace m23::geometry
