// ASF/AMC: forward kinematics against hand-computed bone ends (the axis frame C, dof order, root
// order and orientation), CRLF and Latin-1 bytes, one test per kind of malformed file (file and
// line in every message), and the HDM05 sample (retargeted to SMPL-22 in test_geometry_formats_retarget.cpp).
#include <doctest/doctest.h>

#include "geometry/amc.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;

namespace {

// length 1 => one unit = 1 inch = 0.0254 m. Bone a: +x, length 2, local frame C = Rz(90), dof rx
// (so it turns about C·x = +y); bone b (child of a): +y, length 1, dofs "rz rx".
const char* kAsf =
    "# test skeleton\n"
    ":version 1.10\n"
    ":name T\n"
    ":units\n"
    "  mass 1.0\n"
    "  length 1\n"
    "  angle deg\n"
    ":documentation\n"
    "  free text: with: colons\n"
    ":root\n"
    "   order TX TY TZ RX RY RZ\n"
    "   axis XYZ\n"
    "   position 0 0 0\n"
    "   orientation 0 0 0\n"
    ":bonedata\n"
    "  begin\n"
    "     id 1\n"
    "     name a\n"
    "     direction 1 0 0\n"
    "     length 2\n"
    "     axis 0 0 90 XYZ\n"
    "    dof rx\n"
    "    limits (-160.0 20.0)\n"
    "  end\n"
    "  begin\n"
    "     id 2\n"
    "     name b\n"
    "     direction 0 1 0\n"
    "     length 1\n"
    "     axis 0 0 0 XYZ\n"
    "    dof rz rx\n"
    "    limits (-1 1)\n"
    "           (-2 2)\n"
    "  end\n"
    ":hierarchy\n"
    "  begin\n"
    "    root a\n"
    "    a b\n"
    "  end\n";

const char* kAmc =
    "#!OML:ASF T.asf\n"
    ":FULLY-SPECIFIED\n"
    ":DEGREES\n"
    "1\n"
    "root 1 2 3 0 0 0\n"
    "a 90\n"
    "b 90 0\n"
    "2\n"
    "root 0 0 0 0 90 0\n"
    "a 0\n"
    "b 90 90\n";

void check_end(const Tensor& p, int64_t f, int64_t j, std::array<double, 3> inches) {
  INFO("frame ", f, " joint ", j);
  for (double& v : inches) v *= 0.0254;
  CHECK(distance(point(p, f, j), inches) < 1e-6);
}

}  // namespace

TEST_CASE("ASF/AMC: forward kinematics against hand-computed bone ends") {
  const Asf asf = parse_asf(kAsf, "t.asf");
  REQUIRE(asf.bones.size() == 2);
  CHECK(asf.bones[1].parent == 0);
  CHECK(asf.metres_per_unit() == doctest::Approx(0.0254));
  const Amc amc = parse_amc(kAmc, asf, "t.amc");
  REQUIRE(amc.num_frames == 2);
  CHECK(amc_joint_names(asf) == std::vector<std::string>{"root", "a", "b"});
  const Tensor p = amc_world_positions(asf, amc);
  REQUIRE(p.shape() == Shape{2, 3, 3});
  // Frame 1: a turns by C Rx(90) C^-1 = Ry(90): (2,0,0) -> (0,0,-2); a ends at (1,2,1).
  check_end(p, 0, 0, {1, 2, 3});
  check_end(p, 0, 1, {1, 2, 1});
  // b: world Ry(90)·Rz(90): Rz90 (0,1,0) = (-1,0,0), Ry90 (-1,0,0) = (0,0,1).
  check_end(p, 0, 2, {1, 2, 2});
  // Frame 2: root Ry(90) only: a = Ry90 (2,0,0) = (0,0,-2). b: dofs "rz rx" = (90, 90) give
  // M = Rx(90)·Rz(90) (rz first): Rz90 (0,1,0) = (-1,0,0), Rx90 keeps it; Ry90 -> (0,0,1).
  check_end(p, 1, 1, {0, 0, -2});
  check_end(p, 1, 2, {0, 0, -1});
}

TEST_CASE("ASF/AMC: CRLF line ends, LF-only frame lines and Latin-1 comment bytes") {
  std::string asf_crlf, amc_crlf;
  for (char c : std::string(kAsf)) asf_crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  amc_crlf = "#!OML:ASF X:\\f\xfcr Bonn\\T.ASF\r\n";
  for (char c : std::string(kAmc).substr(std::string(kAmc).find('\n') + 1))
    amc_crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  // HDM05 writes the frame-number lines with LF only.
  const size_t at = amc_crlf.find("\r\n2\r\n");
  REQUIRE(at != std::string::npos);
  amc_crlf.replace(at, 5, "\r\n2\n");
  const Asf asf = parse_asf(asf_crlf, "crlf.asf");
  CHECK(max_abs_diff(amc_world_positions(asf, parse_amc(amc_crlf, asf, "crlf.amc")),
                     amc_world_positions(parse_asf(kAsf), parse_amc(kAmc, parse_asf(kAsf)))) == 0);
}

TEST_CASE("ASF/AMC: malformed files are errors naming the file and the line") {
  const std::string asf = kAsf, amc = kAmc;
  const auto sub = [](const std::string& s, const std::string& from, const std::string& to) {
    const size_t at = s.find(from);
    REQUIRE(at != std::string::npos);
    return s.substr(0, at) + to + s.substr(at + from.size());
  };
  CHECK_ERROR(parse_asf(sub(asf, "     length 2\n", "     lenght 2\n"), "k.asf"),
              "k.asf:20:", "unknown keyword 'lenght' in bone data");
  CHECK_ERROR(parse_asf(sub(asf, "length 2", "length 2,5"), "n.asf"),
              "n.asf:20:", "bone length is not a finite number");
  CHECK_ERROR(parse_asf(sub(asf, "dof rz rx", "dof rz l"), "d.asf"), "d.asf:31:", "unsupported dof 'l'");
  CHECK_ERROR(parse_asf(sub(asf, "    a b\n", "    a c\n"), "h.asf"),
              "h.asf:38:", "unknown bone 'c' in the hierarchy");
  CHECK_ERROR(parse_asf(sub(asf, "    a b\n", ""), "h.asf"), "h.asf:38:", "bone 'b' is not in the hierarchy");
  CHECK_ERROR(parse_asf(sub(asf, ":hierarchy", ":hierarchie"), "s.asf"),
              "s.asf:35:", "unknown section ':hierarchie'");
  CHECK_ERROR(parse_asf(asf.substr(0, asf.find(":hierarchy")), "t.asf"), "t.asf:34:", "truncated");
  CHECK_ERROR(parse_asf(asf.substr(0, asf.find("  end\n  begin")), "t.asf"),
              "t.asf:23:", "bone block without 'end'");
  CHECK_ERROR(parse_asf(sub(asf, "name b", "name a"), "u.asf"), "u.asf:25:", "duplicate bone name 'a'");
  CHECK_ERROR(parse_asf(sub(asf, "axis 0 0 90 XYZ", "axis 0 0 90 XYY"), "x.asf"),
              "x.asf:21:", "order like XYZ");
  CHECK_ERROR(read_asf("/nonexistent/s.asf"), "/nonexistent/s.asf", "cannot open");

  const Asf s = parse_asf(kAsf, "t.asf");
  CHECK_ERROR(parse_amc(sub(amc, "b 90 0\n", "c 90 0\n"), s, "m.amc"), "m.amc:7:", "unknown bone 'c'");
  CHECK_ERROR(parse_amc(sub(amc, "b 90 0\n", "b 90\n"), s, "m.amc"),
              "m.amc:7:", "bone 'b' has 1 values, the ASF gives it 2");
  CHECK_ERROR(parse_amc(sub(amc, "a 90\n", "a 9o\n"), s, "m.amc"),
              "m.amc:6:", "value 1 of bone 'a' is not a finite number");
  CHECK_ERROR(parse_amc(sub(amc, "b 90 0\n", ""), s, "m.amc"),
              "m.amc:7:", "frame 1 (line 4) has no line for bone 'b'");
  CHECK_ERROR(parse_amc(sub(amc, "a 90\n", "a 90\na 90\n"), s, "m.amc"),
              "m.amc:7:", "bone 'a' twice in frame 1");
  CHECK_ERROR(parse_amc(sub(amc, "\n2\n", "\n3\n"), s, "m.amc"), "m.amc:8:", "frame number 3 after frame 1");
  CHECK_ERROR(parse_amc(sub(amc, ":DEGREES", ":GRADS"), s, "m.amc"), "m.amc:3:", "unknown keyword ':GRADS'");
  // Truncated: the last frame lacks bone b.
  CHECK_ERROR(parse_amc(amc.substr(0, amc.size() - std::string("b 90 90\n").size()), s, "m.amc"),
              "m.amc:10:", "frame 2 (line 8) has no line for bone 'b'");
  CHECK_ERROR(read_amc("/nonexistent/m.amc", s), "/nonexistent/m.amc", "cannot open");
}

TEST_CASE("ASF/AMC: the HDM05 sample reads (frame counts, units, an upright actor)") {
  const auto dir = shared_data("hdm05_sample");
  if (dir.empty()) return;
  const Asf asf = read_asf(dir / "HDM_bd.asf");
  CHECK(asf.bones.size() == 30);
  CHECK(asf.metres_per_unit() == doctest::Approx(0.05644).epsilon(1e-3));
  const Amc amc = read_amc(dir / "HDM_bd_squat1Reps_001_120.amc", asf);
  CHECK(amc.num_frames == 140);
  const Tensor p = amc_world_positions(asf, amc);
  // The data README: root height ~17.1 units ~0.97 m; Y is up, so the head ends above the
  // thorax, which ends above the root, which is above the knees and the ankles.
  CHECK(point(p, 0, 0)[1] == doctest::Approx(17.149 * 0.0254 / 0.45).epsilon(1e-5));
  const auto y = [&](const char* bone) { return point(p, 0, asf.find(bone) + 1)[1]; };
  CHECK(y("head") > y("thorax"));
  CHECK(y("thorax") > point(p, 0, 0)[1]);
  CHECK(point(p, 0, 0)[1] > y("lfemur"));
  CHECK(y("lfemur") > y("ltibia"));
  CHECK(y("rfemur") > y("rtibia"));
  CHECK(y("ltibia") < 0.2);
}
