// The procedural motion generator (data/procedural.h): physical sanity of every family
// over several parameter draws (constant bones, floor, no foot sliding in contact, HumanML3D
// features), the semantics each family's captions claim (walks move the root the right way, jumps
// lift it, waves raise a wrist above the head, ...), determinism and the captions themselves.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "data/procedural.h"
#include "geometry/humanml3d.h"
#include "geometry/skeleton.h"

using namespace m23;
using namespace m23::geometry;
using namespace m23::data;

namespace {

constexpr double kFps = 30;
constexpr double kPi = 3.14159265358979323846;
enum J { kPelvis = 0, kLHip = 1, kRHip = 2, kLAnkle = 7, kRAnkle = 8, kLToe = 10, kRToe = 11, kHead = 15 };
enum A { kLShoulder = 16, kRShoulder = 17, kLWrist = 20, kRWrist = 21 };

Params draw(Family f, uint64_t index, uint64_t seed = 11) {
  return draw_params(f, seed, index, ProceduralOptions{});
}

double max_bone_std(const Positions& p) {
  const auto& sk = smpl22();
  double worst = 0;
  for (int j = 1; j < 22; ++j) {
    double s = 0, s2 = 0;
    for (int64_t f = 0; f < p.frames; ++f) {
      const double l = (p(f, j) - p(f, sk.parents[static_cast<size_t>(j)])).norm();
      s += l, s2 += l * l;
    }
    const double n = static_cast<double>(p.frames), m = s / n;
    const double sd = std::sqrt(std::max(0.0, s2 / n - m * m));
    if (sd > 1e-6) MESSAGE("bone " << j << " std " << sd);
    worst = std::max(worst, sd);
  }
  return worst;
}

double min_y(const Positions& p, std::initializer_list<int> joints, int64_t f0 = 0, int64_t f1 = -1) {
  if (f1 < 0) f1 = p.frames;
  double m = 1e9;
  for (int64_t f = f0; f < f1; ++f)
    for (int j : joints) m = std::min(m, p(f, j).y());
  return m;
}
double min_y_all(const Positions& p) {
  double m = 1e9;
  for (const Vec3& v : p.data) m = std::min(m, v.y());
  return m;
}

// Foot contact as HumanML3D detects it (SPEC §8: squared displacement per 1/20 s < 0.002 m²) and
// additionally below 5 cm; returns the mean horizontal speed (m/s) of joint j over its contact
// frames and their count.
// With `toe` >= 0 (a flat foot) the frame also needs that joint within 5 mm of the floor and j
// below `height` at both ends.
std::pair<double, int> contact_slide(const Positions& p, int j, double height = 0.05, int toe = -1) {
  double sum = 0;
  int n = 0;
  for (int64_t f = 0; f + 1 < p.frames; ++f) {
    const Vec3 d = p(f + 1, j) - p(f, j);
    const double d20 = d.norm() * kFps / 20.0;
    if (d20 * d20 >= 0.002 || std::min(p(f, j).y(), p(f + 1, j).y()) >= height) continue;
    if (toe >= 0 && (std::max(p(f, toe).y(), p(f + 1, toe).y()) > 0.005 ||
                     std::max(p(f, j).y(), p(f + 1, j).y()) >= height))
      continue;
    sum += std::hypot(d.x(), d.z()) * kFps;
    ++n;
  }
  return {n ? sum / n : 0.0, n};
}

// The facing angle (about +y, 0 = +z, positive to the left) from the hips, unwrapped over the clip.
std::vector<double> facing(const Positions& p) {
  std::vector<double> a;
  for (int64_t f = 0; f < p.frames; ++f) {
    const Vec3 across = p(f, kLHip) - p(f, kRHip);  // points to the subject's left
    // forward = up × left... with +x left and +z forward: forward = (−left.z, 0, left.x)
    const double ang = std::atan2(-across.z(), across.x());
    if (!a.empty()) {
      double d = ang - std::fmod(a.back(), 2 * kPi);
      while (d > kPi) d -= 2 * kPi;
      while (d < -kPi) d += 2 * kPi;
      a.push_back(a.back() + d);
    } else {
      a.push_back(ang);
    }
  }
  return a;
}

Vec3 root_at(const Positions& p, double seconds) {
  const auto f = std::min<int64_t>(p.frames - 1, std::llround(seconds * kFps));
  return p(f, kPelvis);
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
bool has_word(const std::string& text, const std::string& w) {
  const std::string t = lower(text);
  auto alpha = [&](size_t i) { return i < t.size() && std::isalpha(static_cast<unsigned char>(t[i])); };
  for (size_t at = t.find(w); at != std::string::npos; at = t.find(w, at + 1))
    if ((at == 0 || !alpha(at - 1)) && !alpha(at + w.size())) return true;
  return false;
}

}  // namespace

TEST_CASE("procedural: every family over several draws: constant bones, floor, no sliding, features") {
  for (Family fam : all_families()) {
    for (uint64_t i = 0; i < 6; ++i) {
      const Params p = draw(fam, i);
      const Positions x = generate_motion(p, kFps);
      CAPTURE(family_name(fam));
      CAPTURE(i);
      REQUIRE(x.frames == std::llround(p.seconds * kFps));
      REQUIRE(x.joints == 22);
      CHECK(max_bone_std(x) < 1e-6);
      // Bones are the reference ones times the clip's scale.
      const auto& ref = humanml3d_reference_bone_lengths();
      CHECK(std::abs((x(0, kLAnkle) - x(0, 4)).norm() - ref[7] * p.scale) < 1e-9);
      // Nothing below the floor, and the feet touch it.
      CHECK(min_y_all(x) > -1e-3);
      CHECK(std::abs(min_y(x, {kLAnkle, kRAnkle, kLToe, kRToe})) < 1e-3);
      if (!((fam == Family::Jog || fam == Family::Run) && !p.start_standing))
        CHECK(std::abs(min_y(x, {kLToe, kRToe}, 0, 1)) < 1e-3);  // standing at frame 0
      // Feet in contact do not slide: the toes (the lowest joints, SMPL's foot joints) while in
      // contact as HumanML3D detects it and below 5 cm; the ankles while the foot is flat on the
      // floor (toe down, ankle at its flat height: a rising heel turns the ankle about the toe).
      for (int side = 0; side < 2; ++side) {
        const int toe = side == 0 ? kLToe : kRToe, ankle = side == 0 ? kLAnkle : kRAnkle;
        const auto [slide, n] = contact_slide(x, toe);
        CAPTURE(toe);
        CAPTURE(n);
        CHECK(slide < 0.02);
        const double flat = x(0, ankle).y() - x(0, toe).y();  // frame 0 stands (or mid-stride: skip)
        if ((fam == Family::Jog || fam == Family::Run) && !p.start_standing) continue;
        const auto [aslide, an] = contact_slide(x, ankle, flat + 0.003, toe);
        CAPTURE(an);
        CHECK(aslide < 0.01);
      }
      // Frame 0 faces +z with the root at xz = 0.
      CHECK(std::abs(x(0, kPelvis).x()) < 1e-6);
      CHECK(std::abs(x(0, kPelvis).z()) < 1e-6);
      // HumanML3D's processing accepts the clip.
      const Tensor feats = joints_to_features(x);
      REQUIRE(feats.size(0) == x.frames - 1);
      REQUIRE(feats.size(1) == 263);
      bool finite = true;
      for (int64_t r = 0; r < feats.size(0); ++r)
        for (int64_t c = 0; c < 263; ++c) finite = finite && std::isfinite(feats.at({r, c}));
      CHECK(finite);
    }
  }
}

TEST_CASE("procedural: locomotion goes where it says") {
  for (Family fam : {Family::Walk, Family::Jog, Family::Run}) {
    for (uint64_t i = 0; i < 3; ++i) {
      CAPTURE(family_name(fam));
      Params p = draw(fam, i);
      p.seconds = 4.5;
      p.transition = Transition::None;
      p.direction = Direction::Forward;
      const Positions fwd = generate_motion(p, kFps);
      const Vec3 e = root_at(fwd, 4.0);
      CHECK(e.z() > (fam == Family::Walk ? 1.0 : 3.0));
      CHECK(std::abs(e.x()) < 0.1 * e.z());
      p.direction = Direction::Backward;
      p.speed = fam == Family::Walk ? 0.8 : fam == Family::Jog ? 1.8 : 2.5;
      CHECK(root_at(generate_motion(p, kFps), 4.0).z() < (fam == Family::Run ? -3.0 : -1.0));
      if (fam != Family::Jog) continue;
      p.speed = 1.3;  // the jog's sideways shuffle
      p.direction = Direction::Left;
      const Vec3 jl = root_at(generate_motion(p, kFps), 4.0);
      CHECK(jl.x() > 2.0);
      CHECK(std::abs(jl.z()) < 0.3);
      p.direction = Direction::Right;
      CHECK(root_at(generate_motion(p, kFps), 4.0).x() < -2.0);
    }
  }
  Params p = draw(Family::Walk, 3);
  p.seconds = 4.5;
  p.transition = Transition::None;
  p.speed = 0.5;
  p.direction = Direction::Left;
  const Vec3 l = root_at(generate_motion(p, kFps), 4.0);
  CHECK(l.x() > 0.8);
  CHECK(std::abs(l.z()) < 0.2);
  p.direction = Direction::Right;
  CHECK(root_at(generate_motion(p, kFps), 4.0).x() < -0.8);
}

TEST_CASE("procedural: circles come back near the start after turning >= 300 degrees, the claimed way") {
  for (Family fam : {Family::Walk, Family::Jog, Family::Run})
    for (Direction d : {Direction::CircleLeft, Direction::CircleRight})
      for (uint64_t i = 0; i < 3; ++i) {
        Params p = draw(fam, i);
        p.direction = d;
        p.transition = Transition::None;
        p.seconds = 8;
        p.turn_deg = 360;
        p.speed = fam == Family::Walk ? 1.1 : fam == Family::Jog ? 2.5 : 3.8;  // a circle's speeds
        const Positions x = generate_motion(p, kFps);
        const std::vector<double> a = facing(x);
        const double turned = a.back() - a.front();
        CAPTURE(family_name(fam));
        CHECK((d == Direction::CircleLeft ? turned : -turned) > 300 * kPi / 180);
        const Vec3 e = x(x.frames - 1, kPelvis);
        CHECK(std::hypot(e.x(), e.z()) < 0.3);
      }
}

TEST_CASE("procedural: transitions and turning on the spot") {
  Params p = draw(Family::Walk, 0);
  p.direction = Direction::Forward;
  p.seconds = 7;
  p.transition = Transition::Stop;
  Positions x = generate_motion(p, kFps);
  const Vec3 a = root_at(x, 6.0), b = root_at(x, 7.0);
  CHECK(std::hypot(b.x() - a.x(), b.z() - a.z()) < 0.05);  // stopped
  CHECK(a.z() > 1.5);                                      // after walking
  for (Transition t : {Transition::TurnLeft, Transition::TurnRight}) {
    p.transition = t;
    x = generate_motion(p, kFps);
    const std::vector<double> f = facing(x);
    const double turned = (f.back() - f.front()) * 180 / kPi;
    CHECK(std::abs(turned - (t == Transition::TurnLeft ? 90 : -90)) < 20);
    const Vec3 e = x(x.frames - 1, kPelvis);
    CHECK((t == Transition::TurnLeft ? e.x() : -e.x()) > 1.0);  // walked off toward that side
  }
  for (Side s : {Side::Left, Side::Right}) {
    p = draw(Family::TurnAround, 2);
    p.side = s;
    x = generate_motion(p, kFps);
    const std::vector<double> f = facing(x);
    const double turned = (f.back() - f.front()) * 180 / kPi;
    CHECK(std::abs(turned - (s == Side::Left ? 180 : -180)) < 15);  // ends facing −z, the claimed way
    const Vec3 e = x(x.frames - 1, kPelvis);
    CHECK(std::hypot(e.x(), e.z()) < 0.2);  // on the spot
  }
}

TEST_CASE("procedural: jumps lift the root and both feet; hops on the claimed leg; jumping jacks") {
  for (int variant : {0, 1}) {
    Params p = draw(Family::Jump, 1);
    p.variant = variant;
    p.distance = variant == 1 ? 0.8 : 0.0;
    const Positions x = generate_motion(p, kFps);
    const double stand = x(0, kPelvis).y();
    double best = 0, root_top = 0;
    for (int64_t f = 0; f < x.frames; ++f) {
      best = std::max(best, std::min(x(f, kLToe).y(), x(f, kRToe).y()));
      root_top = std::max(root_top, x(f, kPelvis).y());
    }
    CHECK(root_top > stand + 0.1);
    CHECK(best > 0.1);  // both feet off the ground together
    const Vec3 e = x(x.frames - 1, kPelvis);
    if (variant == 1)
      CHECK(e.z() > 0.8 * p.reps - 0.15);
    else
      CHECK(std::hypot(e.x(), e.z()) < 0.1);
  }
  for (Side s : {Side::Left, Side::Right}) {
    Params p = draw(Family::Hop, 4);
    p.side = s;
    const Positions x = generate_motion(p, kFps);
    const int stance = s == Side::Left ? kLToe : kRToe, free = s == Side::Left ? kRToe : kLToe;
    int raised = 0, stance_air = 0;
    for (int64_t f = 0; f < x.frames; ++f) {
      raised += x(f, free).y() > 0.15;
      stance_air += x(f, stance).y() > 0.03;
    }
    CHECK(raised > 0.3 * static_cast<double>(x.frames));
    CHECK(stance_air >= p.reps);  // it leaves the ground on every hop
    CHECK(std::abs(min_y(x, {stance})) < 1e-3);
  }
  const Params p = draw(Family::JumpingJacks, 5);
  const Positions x = generate_motion(p, kFps);
  double width = 0, above = -1;
  for (int64_t f = 0; f < x.frames; ++f) {
    width = std::max(width, x(f, kLToe).x() - x(f, kRToe).x());
    above = std::max(above, std::min(x(f, kLWrist).y(), x(f, kRWrist).y()) - x(f, kHead).y());
  }
  CHECK(width > 0.45);
  CHECK(above > 0.05);
}

TEST_CASE("procedural: in-place families do what their captions say") {
  for (Side s : {Side::Left, Side::Right, Side::Both}) {
    Params p = draw(Family::Wave, 6);
    p.side = s;
    const Positions x = generate_motion(p, kFps);
    double lw = -1, rw = -1;
    for (int64_t f = 0; f < x.frames; ++f) {
      lw = std::max(lw, x(f, kLWrist).y() - x(f, kHead).y());
      rw = std::max(rw, x(f, kRWrist).y() - x(f, kHead).y());
    }
    CHECK((s != Side::Right) == (lw > 0.05));  // the waving wrist above the head, the other not
    CHECK((s != Side::Left) == (rw > 0.05));
  }
  for (Side s : {Side::Left, Side::Right}) {
    Params p = draw(Family::Kick, 7);
    p.side = s;
    const Positions x = generate_motion(p, kFps);
    const int kick = s == Side::Left ? kLAnkle : kRAnkle, other = s == Side::Left ? kRAnkle : kLAnkle;
    double fwd = 0, up = 0, other_move = 0;
    for (int64_t f = 0; f < x.frames; ++f) {
      fwd = std::max(fwd, x(f, kick).z() - x(0, kick).z());
      up = std::max(up, x(f, kick).y() - x(0, kick).y());
      other_move = std::max(other_move, (x(f, other) - x(0, other)).norm());
    }
    CHECK(fwd > 0.3);
    CHECK(up > 0.25);
    CHECK(other_move < 0.02);
  }
  for (Side s : {Side::Left, Side::Right}) {
    Params p = draw(Family::Punch, 8);
    p.side = s;
    const Positions x = generate_motion(p, kFps);
    double l = 0, r = 0;
    for (int64_t f = 0; f < x.frames; ++f) {
      l = std::max(l, x(f, kLWrist).z() - x(f, kLShoulder).z());
      r = std::max(r, x(f, kRWrist).z() - x(f, kRShoulder).z());
    }
    CHECK((s == Side::Left ? l : r) > 0.38);
    CHECK((s == Side::Left ? r : l) < 0.3);
  }
  for (Family fam : {Family::Squat, Family::Crouch}) {
    const Params p = draw(fam, 9);
    const Positions x = generate_motion(p, kFps);
    CHECK(min_y(x, {kPelvis}) < x(0, kPelvis).y() - (fam == Family::Squat ? 0.15 : 0.3));
  }
  {
    const Params p = draw(Family::Bow, 10);
    const Positions x = generate_motion(p, kFps);
    double fwd = 0;
    for (int64_t f = 0; f < x.frames; ++f) fwd = std::max(fwd, x(f, kHead).z() - x(f, kPelvis).z());
    CHECK(fwd > 0.25);
  }
  {
    Params p = draw(Family::RaiseArms, 12);
    p.variant = 0;
    p.side = Side::Both;
    const Positions x = generate_motion(p, kFps);
    double above = -1;
    for (int64_t f = 0; f < x.frames; ++f)
      above = std::max(above, std::min(x(f, kLWrist).y(), x(f, kRWrist).y()) - x(f, kHead).y());
    CHECK(above > 0.1);
  }
  {
    const Params p = draw(Family::Clap, 13);
    const Positions x = generate_motion(p, kFps);
    double closest = 1e9, widest = 0;
    for (int64_t f = 0; f < x.frames; ++f) {
      const double d = (x(f, kLWrist) - x(f, kRWrist)).norm();
      if (x(f, kLWrist).y() > x(0, kLWrist).y() + 0.2)
        closest = std::min(closest, d), widest = std::max(widest, d);
    }
    CHECK(closest < 0.12);
    CHECK(widest > 0.2);
  }
}

TEST_CASE("procedural: deterministic for a seed, clip i independent of N and of threads") {
  ProceduralOptions o;
  o.clips = 6;
  o.seed = 3;
  o.threads = 1;
  const auto a = generate_procedural(o);
  o.clips = 9;
  o.threads = 2;
  const auto b = generate_procedural(o);
  REQUIRE(a.size() == 6);
  for (size_t i = 0; i < a.size(); ++i) {
    CHECK(a[i].name == b[i].name);
    CHECK(a[i].joints.data == b[i].joints.data);
    REQUIRE(a[i].captions.size() == b[i].captions.size());
    for (size_t c = 0; c < a[i].captions.size(); ++c) CHECK(a[i].captions[c].text == b[i].captions[c].text);
    CHECK(a[i].fps == 30);
  }
  o.seed = 4;
  const auto c = generate_procedural(o);
  CHECK(c[0].joints.data != a[0].joints.data);
  o.families = {Family::Jump, Family::Wave};
  const auto d = generate_procedural(o);
  for (size_t i = 0; i < d.size(); ++i) CHECK(d[i].name.find(i % 2 ? "_wave" : "_jump") != std::string::npos);
}

TEST_CASE("procedural: captions name the action and the side or direction they claim") {
  const std::vector<std::pair<Family, std::vector<std::string>>> words = {
      {Family::Walk, {"walk", "walks", "walking", "sidesteps", "steps", "side"}},
      {Family::Jog, {"jog", "jogs", "jogging"}},
      {Family::Run, {"run", "runs", "running", "sprints"}},
      {Family::TurnAround, {"turns"}},
      {Family::Stand, {"stands", "standing"}},
      {Family::Squat, {"squat", "squats"}},
      {Family::Crouch, {"crouch", "crouches", "crouched"}},
      {Family::Kick, {"kick", "kicks"}},
      {Family::Punch, {"punch", "punches"}},
      {Family::Wave, {"waves"}},
      {Family::RaiseArms, {"raises", "lifts"}},
      {Family::Bow, {"bow", "bows"}},
      {Family::Clap, {"claps", "clapping"}},
      {Family::Jump, {"jump", "jumps"}},
      {Family::Hop, {"hops"}},
      {Family::JumpingJacks, {"jumping"}},
  };
  for (const auto& [fam, keys] : words) {
    for (uint64_t i = 0; i < 20; ++i) {
      const Params p = draw(fam, i);
      const auto caps = make_captions(p, 11, i);
      CAPTURE(family_name(fam));
      CHECK(caps.size() >= 3);
      CHECK(caps.size() <= 5);
      for (size_t a = 0; a < caps.size(); ++a)
        for (size_t b = a + 1; b < caps.size(); ++b) CHECK(lower(caps[a].text) != lower(caps[b].text));
      // What the parameters say the side is (the subject's own).
      bool left = false, right = false, any = false;
      if (fam == Family::Walk || fam == Family::Jog || fam == Family::Run) {
        left = p.direction == Direction::Left || p.direction == Direction::CircleLeft ||
               p.transition == Transition::TurnLeft;
        right = p.direction == Direction::Right || p.direction == Direction::CircleRight ||
                p.transition == Transition::TurnRight;
      } else if (fam == Family::TurnAround || fam == Family::Kick || fam == Family::Punch ||
                 fam == Family::Wave || fam == Family::RaiseArms || fam == Family::Hop) {
        left = p.side == Side::Left || (fam == Family::Punch && p.side == Side::Both);
        right = p.side == Side::Right || (fam == Family::Punch && p.side == Side::Both);
      }
      for (const Caption& c : caps) {
        CAPTURE(c.text);
        bool named = false;
        for (const std::string& k : keys) named = named || has_word(c.text, k);
        CHECK(named);
        CHECK((!has_word(c.text, "left") || left));
        CHECK((!has_word(c.text, "right") || right));
        CHECK((!has_word(c.text, "clockwise") || p.direction == Direction::CircleRight));
        CHECK((!has_word(c.text, "counterclockwise") || p.direction == Direction::CircleLeft));
        any = any || has_word(c.text, "left") || has_word(c.text, "right");
        CHECK(c.start == 0);
        CHECK(c.end == 0);
      }
      // A clip whose motion has a side says it in at least one caption (a circle may say
      // "clockwise" instead; a turn around may just say "turns around").
      if ((left || right) && fam != Family::TurnAround && fam != Family::Punch &&
          !(p.direction == Direction::CircleLeft || p.direction == Direction::CircleRight))
        CHECK(any);
    }
  }
}

TEST_CASE("procedural: errors") {
  CHECK_THROWS_WITH_AS(family_from_name("swim"), doctest::Contains("unknown family 'swim'"), Error);
  CHECK(family_from_name("jumping_jacks") == Family::JumpingJacks);
  CHECK(all_families().size() == kNumFamilies);
  ProceduralOptions o;
  o.min_seconds = 5;
  o.max_seconds = 3;
  CHECK_THROWS_AS(draw_params(Family::Walk, 0, 0, o), Error);
  Params p;
  p.seconds = 0;
  CHECK_THROWS_AS(generate_motion(p), Error);
  // Seconds stay in the range asked for.
  o.min_seconds = 2;
  o.max_seconds = 3;
  for (Family f : all_families()) {
    const Params q = draw_params(f, 1, 2, o);
    CHECK(q.seconds >= 2);
    CHECK(q.seconds <= 3);
  }
}
