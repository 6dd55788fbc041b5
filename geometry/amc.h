#pragma once
// Acclaim ASF (skeleton) and AMC (motion) files, as the CMU and HDM05 databases use them.
//
// ASF: :units (mass, length, angle), :root (order, axis, position, orientation), :bonedata
// (begin/end blocks: id, name, direction, length, axis a b c ORDER, dof, limits, ...) and
// :hierarchy (begin; "parent child child ..." lines; end). AMC: header lines (# comments,
// :FULLY-SPECIFIED, :DEGREES or :RADIANS), then per frame a frame-number line followed by one
// "bone v1 v2 ..." line for the root and every bone with DOFs. CRLF and LF line ends are both
// read, '#' lines are skipped without decoding (HDM05's comment holds a Latin-1 byte). Malformed
// files are an m23::Error "read_asf|read_amc: <file>:<line>: <problem>".
//
// Forward kinematics (the Acclaim convention): a bone's rest frame C comes from its `axis` Euler
// angles; its AMC rotation M (its dof values, applied in the listed order: "rx ry rz" gives
// M = Rz · Ry · Rx with column vectors) acts in that frame, so the bone turns by C · M · C⁻¹;
// world(b) = world(parent) · C M C⁻¹ and the bone's END = end(parent) + world(b) · direction ·
// length. The root turns by C_root · M_root · C_root⁻¹ (orientation / order) and sits at
// position + (TX, TY, TZ).
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/tensor.h"

namespace m23::geometry {

enum class AcclaimDof : uint8_t { TX, TY, TZ, RX, RY, RZ };

struct AsfBone {
  std::string name;
  std::array<double, 3> direction{0, 0, 0};  // unit vector, global frame at rest
  double length = 0;                         // ASF length units
  std::array<double, 3> axis{0, 0, 0};       // Euler angles of the local frame C (ASF angle unit)
  std::string axis_order = "XYZ";            // the order those angles apply in
  std::vector<AcclaimDof> dofs;              // RX/RY/RZ only (in AMC value order)
  int parent = -1;                           // index into Asf::bones, -1 = the root
};

struct Asf {
  double length_unit = 1.0;            // ":units length": 1 ASF unit = 1/length_unit inch
  bool degrees = true;                 // ":units angle"
  std::vector<AcclaimDof> root_order;  // the 6 root values of an AMC line, in order
  std::string root_axis = "XYZ";
  std::array<double, 3> root_position{0, 0, 0}, root_orientation{0, 0, 0};
  std::vector<AsfBone> bones;  // file order; parents may come after children

  double metres_per_unit() const { return 0.0254 / length_unit; }
  int find(std::string_view name) const;  // index or -1
};

struct Amc {
  int64_t num_frames = 0;
  // values[f][0] = the 6 root values (Asf::root_order); values[f][1 + b] = bone b's dof values
  // (empty for bones without DOFs). Angles in degrees.
  std::vector<std::vector<std::vector<double>>> values;
};

Asf read_asf(const std::filesystem::path& path);
Asf parse_asf(std::string text, std::string source = "<memory>");
// The AMC must fit `asf`: every frame gives the root and every bone with DOFs once.
Amc read_amc(const std::filesystem::path& path, const Asf& asf);
Amc parse_amc(std::string text, const Asf& asf, std::string source = "<memory>");

// "root" followed by the bone names (in Asf::bones order): the joints of amc_world_positions.
std::vector<std::string> amc_joint_names(const Asf& asf);
// (num_frames, 1 + bones, 3) world positions in METRES: the root, then each bone's end.
Tensor amc_world_positions(const Asf& asf, const Amc& amc);

}  // namespace m23::geometry
