// The procedural generator's driver: family names, parameter draws, one clip, N clips in parallel
// (procedural.h).
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "data/procedural_internal.h"
#include "geometry/humanml3d.h"
#include "tensor/error.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace m23::data {
using geometry::align_first_frame;
using geometry::Positions;

using namespace proc;

namespace {

struct FamilyInfo {
  Family family;
  std::string_view name, description;
};

constexpr FamilyInfo kFamilies[kNumFamilies] = {
    {Family::Walk, "walk",
     "walking 1.0-1.5 m/s forward (backward 0.6-1.1, sideways 0.35-0.7), or in a circle to the left/right; "
     "from rest or in stride; some then stop or turn left/right"},
    {Family::Jog, "jog",
     "jogging 2-3 m/s forward, backward (slower), sideways (a 1-1.6 m/s shuffle) or in a circle; some then "
     "stop or "
     "turn"},
    {Family::Run, "run", "running 3-4.5 m/s forward, backward (2.2-3) or in a circle; some then turn"},
    {Family::TurnAround, "turn_around",
     "standing, then turning 180 degrees on the spot to the left or right"},
    {Family::Stand, "stand", "standing: weight shifts, looking around (variant 1) or still"},
    {Family::Squat, "squat", "1-4 squats, depth and tempo vary, arms forward"},
    {Family::Crouch, "crouch", "crouching down low and holding, standing back up in variant 1"},
    {Family::Kick, "kick", "1-3 front kicks with the left or right leg, the stance foot planted"},
    {Family::Punch, "punch", "2-6 straight punches from a guard: left, right or alternating (both)"},
    {Family::Wave, "wave", "waving above the head with the left, right or both hands"},
    {Family::RaiseArms, "raise_arms",
     "raising one or both arms overhead (variant 0), to the sides (1) or forward (2), then lowering"},
    {Family::Bow, "bow", "bowing forward 30-75 degrees and straightening up"},
    {Family::Clap, "clap", "clapping in front of the chest (variant 0) or above the head (1)"},
    {Family::Jump, "jump", "1-3 jumps in place (variant 0) or forward 0.3-1.2 m (variant 1)"},
    {Family::Hop, "hop", "2-6 hops on the left or right leg, in place or forward"},
    {Family::JumpingJacks, "jumping_jacks", "2-6 jumping jacks (feet apart and arms overhead, then back)"},
};

}  // namespace

std::string_view family_name(Family f) { return kFamilies[static_cast<int>(f)].name; }
std::string_view family_description(Family f) { return kFamilies[static_cast<int>(f)].description; }

std::vector<Family> all_families() {
  std::vector<Family> v;
  for (const auto& i : kFamilies) v.push_back(i.family);
  return v;
}

Family family_from_name(std::string_view name) {
  std::vector<std::string_view> names;
  for (const auto& i : kFamilies) {
    if (i.name == name) return i.family;
    names.push_back(i.name);
  }
  throw Error(fmt::format("procedural: unknown family '{}' (known: {})", name, fmt::join(names, ", ")));
}

Params draw_params(Family f, uint64_t seed, uint64_t index, const ProceduralOptions& o) {
  M23_CHECK(o.min_seconds >= 1 && o.max_seconds >= o.min_seconds,
            "procedural: seconds range [{}, {}] must have 1 <= min <= max", o.min_seconds, o.max_seconds);
  Rng r(seed, index);
  Params p;
  p.family = f;
  p.scale = r.uniform(0.94, 1.06);
  p.stance_width = r.uniform(0.16, 0.24);
  p.start_delay = r.uniform(0.3, 0.8);
  p.amplitude = r.uniform();
  p.side = r.pick(std::vector<Side>{Side::Left, Side::Right, Side::Both});
  p.variant = r.integer(0, 1);
  // The seconds a family would like, then clamped into the options' range.
  auto seconds = [&](double lo, double hi) {
    lo = std::clamp(lo, o.min_seconds, o.max_seconds);
    hi = std::clamp(hi, lo, o.max_seconds);
    return r.uniform(lo, hi);
  };
  switch (f) {
    case Family::Walk:
    case Family::Jog:
    case Family::Run: {
      const double u = r.uniform();
      std::vector<Direction> dirs = {Direction::Forward,    Direction::Forward, Direction::Backward,
                                     Direction::Left,       Direction::Right,   Direction::CircleLeft,
                                     Direction::CircleRight};
      if (f == Family::Jog)
        dirs = {Direction::Forward, Direction::Forward,    Direction::Backward,   Direction::Left,
                Direction::Right,   Direction::CircleLeft, Direction::CircleRight};
      if (f == Family::Run)
        dirs = {Direction::Forward, Direction::Forward, Direction::Backward, Direction::CircleLeft,
                Direction::CircleRight};
      p.direction = r.pick(dirs);
      const bool circle = p.direction == Direction::CircleLeft || p.direction == Direction::CircleRight;
      if (f == Family::Walk) {
        p.speed = 1.0 + 0.5 * u;
        if (p.direction == Direction::Backward) p.speed = 0.6 + 0.5 * u;
        if (p.direction == Direction::Left || p.direction == Direction::Right) p.speed = 0.35 + 0.35 * u;
        if (circle) p.speed = 0.9 + 0.4 * u;
      } else if (f == Family::Jog) {
        p.speed = p.direction == Direction::Backward ? 1.5 + 0.7 * u : 2.0 + 1.0 * u;
        if (p.direction == Direction::Left || p.direction == Direction::Right)
          p.speed = 1.0 + 0.6 * u;  // a shuffle
      } else {
        p.speed = p.direction == Direction::Backward ? 2.2 + 0.8 * u : 3.0 + 1.5 * u;
      }
      p.start_standing = f == Family::Walk && r.chance(0.5);
      p.transition = Transition::None;
      if (p.direction == Direction::Forward) {
        const double t = r.uniform();
        if (f != Family::Run && t < 0.2)
          p.transition = Transition::Stop;
        else if (t < 0.32)
          p.transition = Transition::TurnLeft;
        else if (t < 0.44)
          p.transition = Transition::TurnRight;
      }
      p.turn_deg = 90;
      if (circle) {
        // One lap over the clip: the gait sets the radius from the distance covered.
        p.seconds = seconds(6.5, 10);
        p.turn_deg = 360;
      } else {
        p.seconds = seconds(p.transition == Transition::None ? 2.5 : 5, f == Family::Walk ? 10 : 7);
      }
      break;
    }
    case Family::TurnAround:
      p.side = r.chance(0.5) ? Side::Left : Side::Right;
      p.turn_deg = 180;
      p.tempo = 1 / r.uniform(1.3, 2.2);  // 1 / turn duration
      p.seconds = seconds(p.start_delay + 1 / p.tempo + 1.0, p.start_delay + 1 / p.tempo + 2.5);
      break;
    case Family::Stand:
      p.seconds = seconds(2.5, 8);
      break;
    case Family::Squat:
      p.tempo = r.uniform(0.35, 0.7);  // squats per second
      p.seconds = seconds(3, 10);
      p.reps = std::max(1, std::min(4, static_cast<int>((p.seconds - p.start_delay - 0.4) * p.tempo)));
      break;
    case Family::Crouch:
      p.seconds = seconds(3, 7);
      break;
    case Family::Kick:
    case Family::Punch:
    case Family::Wave:
    case Family::Clap: {
      if (f == Family::Kick) p.side = r.chance(0.5) ? Side::Left : Side::Right;
      const double lo = f == Family::Kick ? 0.6 : f == Family::Punch ? 1.4 : f == Family::Wave ? 1.5 : 2.2;
      const double hi = f == Family::Kick ? 1.1 : f == Family::Punch ? 2.5 : f == Family::Wave ? 3.0 : 4.0;
      p.tempo = r.uniform(lo, hi);
      p.seconds = seconds(2.5, 8);
      const int max_reps = f == Family::Kick ? 3 : f == Family::Punch ? 6 : f == Family::Wave ? 6 : 10;
      const double active = p.seconds - p.start_delay - (f == Family::Wave ? 1.4 : 0.8);
      p.reps = std::clamp(static_cast<int>(active * p.tempo), 1, max_reps);
      if (f == Family::Punch) p.reps = std::max(p.reps, 2);
      break;
    }
    case Family::RaiseArms:
      p.variant = r.integer(0, 2);
      p.seconds = seconds(2.5, 7);
      break;
    case Family::Bow:
      p.seconds = seconds(2.5, 6);
      break;
    case Family::Jump:
      p.distance = p.variant == 1 ? r.uniform(0.3, 1.2) : 0.0;
      p.seconds = seconds(2.5, 7);
      p.reps = std::clamp(static_cast<int>((p.seconds - p.start_delay - 0.9) / 1.3), 1, 3);
      break;
    case Family::Hop:
      p.side = r.chance(0.5) ? Side::Left : Side::Right;
      p.distance = p.variant == 1 ? r.uniform(0.15, 0.4) : 0.0;
      p.seconds = seconds(2.5, 6);
      p.reps = std::clamp(static_cast<int>((p.seconds - p.start_delay - 1.5) / 0.5), 2, 6);
      break;
    case Family::JumpingJacks:
      p.seconds = seconds(3, 8);
      p.reps = std::clamp(static_cast<int>((p.seconds - p.start_delay - 0.8) / 1.05), 2, 6);
      break;
  }
  return p;
}

Positions generate_motion(const Params& p, double fps) {
  M23_CHECK(fps >= 10 && fps <= 240, "procedural: fps {} outside [10, 240]", fps);
  M23_CHECK(p.seconds > 0 && p.seconds <= 600, "procedural: clip length {} s outside (0, 600]", p.seconds);
  const Body body(p.scale);
  std::vector<FrameSpec> specs;
  switch (p.family) {
    case Family::Walk:
    case Family::Jog:
    case Family::Run:
    case Family::TurnAround:
      specs = gait_specs(p, body, fps);
      break;
    case Family::Jump:
    case Family::Hop:
    case Family::JumpingJacks:
      specs = ballistic_specs(p, body, fps);
      break;
    default:
      specs = inplace_specs(p, body, fps);
      break;
  }
  Positions joints = build_motion(std::move(specs), body);
  // HumanML3D's frame-0 convention: root at xz = 0, facing +z (a rigid turn about y, so the floor
  // and every contact are unchanged).
  align_first_frame(joints);
  return joints;
}

Clip3D generate_clip(Family f, uint64_t index, const ProceduralOptions& o) {
  const Params p = draw_params(f, o.seed, index, o);
  Clip3D c;
  c.name = fmt::format("P{:06d}_{}", index, family_name(f));
  c.joints = generate_motion(p, o.fps);
  c.fps = o.fps;
  c.captions = make_captions(p, o.seed, index);
  return c;
}

std::vector<Clip3D> generate_procedural(const ProceduralOptions& o, void (*progress)(int, int)) {
  M23_CHECK(o.clips >= 0 && o.clips <= 10000000, "procedural: {} clips is outside [0, 10000000]", o.clips);
  const std::vector<Family> fam = o.families.empty() ? all_families() : o.families;
  std::vector<Clip3D> clips(static_cast<size_t>(o.clips));
  std::string error;
  int done = 0;
#ifdef _OPENMP
  const int threads = o.threads > 0 ? o.threads : omp_get_max_threads();
#pragma omp parallel for schedule(dynamic, 4) num_threads(threads)
#endif
  for (int i = 0; i < o.clips; ++i) {
    try {
      clips[static_cast<size_t>(i)] =
          generate_clip(fam[static_cast<size_t>(i) % fam.size()], static_cast<uint64_t>(i), o);
    } catch (const std::exception& e) {
#ifdef _OPENMP
#pragma omp critical(m23_procedural_error)
#endif
      if (error.empty()) error = e.what();
    }
    if (progress) {
#ifdef _OPENMP
      if (omp_get_thread_num() == 0) {
        int d;
#pragma omp atomic read
        d = done;
        progress(d, o.clips);
      }
#pragma omp atomic
#endif
      ++done;
    }
  }
  if (!error.empty()) throw Error(error);
  if (progress) progress(o.clips, o.clips);
  return clips;
}

}  // namespace m23::data
