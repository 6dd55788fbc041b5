// BVH reader and writer: forward kinematics against hand-computed positions (channel order,
// composition order, position channels replacing OFFSET), format/parse round trips, one test per
// kind of malformed file (each error names the file and the line), and the Bandai-Namco files.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <fstream>

#include "geometry/bvh.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;

namespace {

// Root R at (1,2,3) rotated Rz(90)·Rx(0)·Ry(0); child A (OFFSET 2 0 0) with channels in Z X Y
// order; A's End Site (0 1 0); a second child B with position channels (OFFSET 7 7 7 replaced).
const char* kTiny =
    "HIERARCHY\n"
    "ROOT R\n"
    "{\n"
    "  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT A\n"
    "  {\n"
    "    OFFSET 2 0 0\n"
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 0 1 0\n"
    "    }\n"
    "  }\n"
    "  JOINT B\n"
    "  {\n"
    "    OFFSET 7 7 7\n"
    "    CHANNELS 3 Xposition Yposition Zposition\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 2\n"
    "Frame Time: 0.05\n"
    "1 2 3 90 0 0 90 90 0 0 0 1\n"
    "0 0 0 0 0 0 0 0 0 0 1 0\n";

void check_point(const Tensor& p, int64_t f, int64_t j, std::array<double, 3> want) {
  INFO("frame ", f, " joint ", j);
  CHECK(distance(point(p, f, j), want) < 1e-5);
}

}  // namespace

TEST_CASE("BVH: hierarchy, channels and forward kinematics against hand-computed positions") {
  const Bvh b = parse_bvh(kTiny, "tiny.bvh");
  REQUIRE(b.joints.size() == 4);
  CHECK(b.joint_names() == std::vector<std::string>{"R", "A", "A_End", "B"});
  CHECK(b.joints[2].end_site);
  CHECK(b.joints[2].parent == 1);
  CHECK(b.joints[3].parent == 0);
  CHECK(b.num_channels == 12);
  CHECK(b.joints[1].first_channel == 6);
  CHECK(b.joints[3].first_channel == 9);
  CHECK(b.joints[1].channels ==
        std::vector<BvhChannel>{BvhChannel::Zrotation, BvhChannel::Xrotation, BvhChannel::Yrotation});
  CHECK(b.num_frames == 2);
  CHECK(b.fps() == doctest::Approx(20.0));
  const Tensor p = bvh_world_positions(b);
  REQUIRE(p.shape() == Shape{2, 4, 3});
  // Frame 0: Rz(90) maps x -> y. A = (1,2,3) + Rz90 (2,0,0) = (1,4,3).
  check_point(p, 0, 0, {1, 2, 3});
  check_point(p, 0, 1, {1, 4, 3});
  // A's rotation Rz(90)·Rx(90) (listed order): Rx90 (0,1,0) = (0,0,1), Rz90 keeps it; then the
  // root's Rz90 keeps it too: End = A + (0,0,1). (The reverse order Rx·Rz would give A + (-1,0,0)
  // rotated by the root, i.e. (1,3,3).)
  check_point(p, 0, 2, {1, 4, 4});
  // B's position channels (0,0,1) replace its OFFSET (7,7,7): B = root + Rz90 (0,0,1).
  check_point(p, 0, 3, {1, 2, 4});
  // Frame 1: identity everywhere.
  check_point(p, 1, 0, {0, 0, 0});
  check_point(p, 1, 1, {2, 0, 0});
  check_point(p, 1, 2, {2, 1, 0});
  check_point(p, 1, 3, {0, 1, 0});
}

TEST_CASE("BVH: Y/X order and composition along a chain") {
  // Root rotated Ry(90) maps z -> x, x -> -z. Child C (OFFSET 0 0 1) rotated "Xrotation Yrotation"
  // = Rx(90)·Ry(90); End (1 0 0): Ry90 (1,0,0) = (0,0,-1); Rx90 (0,0,-1) = (0,1,0); root Ry90
  // keeps it: End = C + (0,1,0). C = Ry90 (0,0,1) = (1,0,0).
  const std::string text =
      "HIERARCHY\nROOT Q\n{\n OFFSET 0 0 0\n CHANNELS 3 Yrotation Xrotation Zrotation\n"
      " JOINT C\n {\n  OFFSET 0 0 1\n  CHANNELS 2 Xrotation Yrotation\n"
      "  End Site\n  {\n   OFFSET 1 0 0\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n"
      "90 0 0 90 90\n";
  const Tensor p = bvh_world_positions(parse_bvh(text, "chain.bvh"));
  check_point(p, 0, 1, {1, 0, 0});
  check_point(p, 0, 2, {1, 1, 0});
}

TEST_CASE("BVH: format then parse is the identity (hierarchy, channels, motion)") {
  Bvh b = parse_bvh(kTiny, "tiny.bvh");
  b.motion[0] = 1.0 / 3.0;
  b.motion[4] = -123.456789012;
  const Bvh c = parse_bvh(format_bvh(b), "again.bvh");
  REQUIRE(c.joints.size() == b.joints.size());
  for (size_t i = 0; i < b.joints.size(); ++i) {
    CHECK(c.joints[i].name == b.joints[i].name);
    CHECK(c.joints[i].parent == b.joints[i].parent);
    CHECK(c.joints[i].offset == b.joints[i].offset);
    CHECK(c.joints[i].channels == b.joints[i].channels);
  }
  CHECK(c.frame_time == doctest::Approx(b.frame_time));
  REQUIRE(c.motion.size() == b.motion.size());
  for (size_t i = 0; i < b.motion.size(); ++i)
    CHECK(c.motion[i] == doctest::Approx(b.motion[i]).epsilon(1e-8));
  CHECK(max_abs_diff(bvh_world_positions(b), bvh_world_positions(c)) < 1e-6);

  // write_bvh is atomic and refuses inconsistent motion without writing.
  TempDir dir;
  write_bvh(dir / "t.bvh", b);
  CHECK(bvh_world_positions(read_bvh(dir / "t.bvh")).shape() == Shape{2, 4, 3});
  Bvh bad = b;
  bad.motion.pop_back();
  CHECK_ERROR(write_bvh(dir / "bad.bvh", bad), "format_bvh", "motion has 23 values");
  bad = b;
  bad.motion[3] = NAN;
  CHECK_ERROR(write_bvh(dir / "bad.bvh", bad), "format_bvh", "not finite");
  CHECK(!std::filesystem::exists(dir / "bad.bvh"));
  CHECK(dir.files() == std::vector<std::string>{"t.bvh"});
}

TEST_CASE("BVH: every malformed file is an error naming the file and the line") {
  const std::string good = kTiny;
  const auto replaced = [&](const std::string& from, const std::string& to) {
    const size_t at = good.find(from);
    REQUIRE(at != std::string::npos);
    return good.substr(0, at) + to + good.substr(at + from.size());
  };
  // Truncated: one frame line missing; the last line is 24.
  CHECK_ERROR(parse_bvh(replaced("0 0 0 0 0 0 0 0 0 0 1 0\n", ""), "t.bvh"),
              "t.bvh:24:", "truncated: 'Frames: 2' but 1 frame lines");
  // Truncated inside the hierarchy.
  CHECK_ERROR(parse_bvh(good.substr(0, good.find("  JOINT B")), "h.bvh"),
              "h.bvh:14:", "unexpected end of file");
  // Wrong number of values on frame line 25.
  CHECK_ERROR(parse_bvh(replaced("0 0 0 0 0 0 0 0 0 0 1 0", "0 0 0 0 0 0 0 0 0 0 1"), "c.bvh"),
              "c.bvh:25:", "frame 1 has 11 values, the hierarchy has 12 channels");
  CHECK_ERROR(parse_bvh(good + "1 2 3 4 5 6 7 8 9 10 11 12\n", "x.bvh"), "x.bvh:26:", "more frame lines");
  // Unknown keyword in a joint (line 9) and at the top level.
  CHECK_ERROR(parse_bvh(replaced("    CHANNELS 3 Zrotation", "    CHANELS 3 Zrotation"), "k.bvh"),
              "k.bvh:9:", "unknown keyword 'CHANELS' in joint 'A'");
  CHECK_ERROR(parse_bvh(replaced("MOTION", "MOTON"), "m.bvh"), "m.bvh:21:", "unknown keyword 'MOTON'");
  CHECK_ERROR(parse_bvh(replaced("  CHANNELS 3 Xposition", "  CHANNELS 3 Wposition"), "w.bvh"),
              "w.bvh:18:", "unknown channel 'Wposition'");
  CHECK_ERROR(
      parse_bvh(replaced("      OFFSET 0 1 0\n", "      OFFSET 0 1 0\n CHANNELS 1 Xrotation\n"), "e.bvh"),
      "e.bvh:13:", "unknown keyword 'CHANNELS' in End Site of 'A'");
  // Bad numbers: in an OFFSET (line 8), in a frame (line 24), the frame count and frame time.
  CHECK_ERROR(parse_bvh(replaced("OFFSET 2 0 0", "OFFSET 2 0x1 0"), "o.bvh"),
              "o.bvh:8:", "OFFSET value is not a finite number: '0x1'");
  CHECK_ERROR(parse_bvh(replaced("1 2 3 90", "1 2 3 9O"), "n.bvh"),
              "n.bvh:24:", "frame 0 value 3 is not a finite number: '9O'");
  CHECK_ERROR(parse_bvh(replaced("1 2 3 90", "1 2 nan 90"), "n.bvh"),
              "n.bvh:24:", "not a finite number: 'nan'");
  CHECK_ERROR(parse_bvh(replaced("Frames: 2", "Frames: 2.5"), "f.bvh"), "f.bvh:22:", "frame count");
  CHECK_ERROR(parse_bvh(replaced("Frame Time: 0.05", "Frame Time: 0"), "f.bvh"),
              "f.bvh:23:", "frame time must be > 0");
  CHECK_ERROR(parse_bvh(replaced("Frame Time: 0.05", "Frame Time: 0.05 1"), "f.bvh"),
              "f.bvh:23:", "unexpected values after the frame time");
  CHECK_ERROR(parse_bvh(replaced("Frames: 2", "Frame: 2"), "f.bvh"),
              "f.bvh:22:", "expected 'Frames:', found 'Frame:'");
  // Structure: duplicate names, missing name, channel counts, a missing header.
  CHECK_ERROR(parse_bvh(replaced("JOINT B", "JOINT A"), "d.bvh"), "d.bvh:15:", "duplicate joint name 'A'");
  CHECK_ERROR(parse_bvh(replaced("JOINT B\n", "JOINT\n"), "d.bvh"), "d.bvh:15:", "missing joint name");
  CHECK_ERROR(parse_bvh(replaced("CHANNELS 3 Xposition", "CHANNELS 7 Xposition"), "d.bvh"),
              "d.bvh:18:", "channel count must be 0..6");
  CHECK_ERROR(parse_bvh(replaced("CHANNELS 3 Zrotation Xrotation Yrotation",
                                 "CHANNELS 3 Zrotation Xrotation Zrotation"),
                        "d.bvh"),
              "d.bvh:9:", "channel 'Zrotation' twice");
  CHECK_ERROR(parse_bvh(replaced("HIERARCHY", "HIERARCHIE"), "d.bvh"), "d.bvh:1:", "expected 'HIERARCHY'");
  CHECK_ERROR(parse_bvh("", "empty.bvh"), "empty.bvh:1:", "unexpected end of file");
  CHECK_ERROR(read_bvh("/nonexistent/x.bvh"), "/nonexistent/x.bvh", "cannot open");
  // Values no body has: positions or angles past 1e9 (1e308 would give inf and NaN joints).
  CHECK_ERROR(parse_bvh(replaced("1 2 3 90", "1 2 1e308 90"), "v.bvh"),
              "v.bvh:24:", "frame 0 value 2 is 1e308, beyond ±1e+09");
  CHECK_ERROR(parse_bvh(replaced("OFFSET 2 0 0", "OFFSET 2 -3e9 0"), "v.bvh"),
              "v.bvh:8:", "OFFSET value -3000000000 of joint 'A' is beyond ±1e+09");
  // A header claiming a billion frames over two lines: the truncation error, not an allocation of
  // what the header claims.
  CHECK_ERROR(parse_bvh(replaced("Frames: 2", "Frames: 1000000000"), "f.bvh"),
              "f.bvh:", "truncated: 'Frames: 1000000000' but 2 frame lines");
  CHECK_ERROR(read_bvh("/dev/zero"), "/dev/zero", "more than 1024 MiB");
}

TEST_CASE("BVH: nesting is bounded (a hostile file is an error, not a stack overflow)") {
  const auto nested = [](int depth) {
    std::string t = "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n";
    for (int i = 1; i < depth; ++i) t += fmt::format("JOINT j{}\n{{\n OFFSET 0 1 0\n CHANNELS 0\n", i);
    t += "End Site\n{\n OFFSET 0 1 0\n}\n";
    for (int i = 0; i < depth; ++i) t += "}\n";
    return t + "MOTION\nFrames: 1\nFrame Time: 0.05\n0 0 0\n";
  };
  // kMaxBvhDepth joints in a chain (the End Site one deeper than the last) read; 20,000 are refused
  // at the first joint past the bound (line 5 + 4 per joint).
  CHECK(parse_bvh(nested(kMaxBvhDepth - 1), "ok.bvh").joints.size() == static_cast<size_t>(kMaxBvhDepth));
  CHECK_ERROR(parse_bvh(nested(20000), "deep.bvh"), fmt::format("deep.bvh:{}:", 6 + 4 * (kMaxBvhDepth - 1)),
              "the hierarchy nests deeper than 256 joints");
}

TEST_CASE("BVH: CRLF line ends and tabs read like LF and spaces") {
  std::string crlf;
  for (char ch : std::string(kTiny)) {
    if (ch == '\n') crlf += '\r';
    crlf += ch == ' ' ? '\t' : ch;
  }
  CHECK(max_abs_diff(bvh_world_positions(parse_bvh(crlf)), bvh_world_positions(parse_bvh(kTiny))) == 0);
}

TEST_CASE("BVH: Bandai-Namco walk clip (hierarchy, 132 channels, positions in cm)") {
  const auto dir = shared_data("bandai");
  if (dir.empty()) return;
  const Bvh b = read_bvh(dir / "d1" / "dataset-1_walk_normal_001.bvh");
  CHECK(b.joints.size() == 27);  // 22 joints + 5 End Sites
  CHECK(b.num_channels == 132);
  CHECK(b.fps() == doctest::Approx(30.0).epsilon(1e-5));
  const Tensor p = bvh_world_positions(b);
  // The data README: at frame 0 the head is at y ~ 138 cm, the toes 4..14, and the clip travels
  // from z ~ -407 to +400 cm.
  CHECK(p.at({0, b.find("Head"), 1}) == doctest::Approx(138).epsilon(0.02));
  for (const char* toe : {"Toes_L", "Toes_R"}) {
    CHECK(p.at({0, b.find(toe), 1}) > 3);
    CHECK(p.at({0, b.find(toe), 1}) < 15);
  }
  const int hips = b.find("Hips");
  CHECK(p.at({0, hips, 2}) == doctest::Approx(-407).epsilon(0.03));
  CHECK(p.at({b.num_frames - 1, hips, 2}) == doctest::Approx(400).epsilon(0.03));
}
