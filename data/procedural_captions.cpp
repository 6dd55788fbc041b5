// Captions of procedural clips: several phrasings per family, filled from the parameters (speed,
// direction, side, count, depth), HumanML3D-like ("a person walks forward slowly."). Every caption
// names the family's action word and, when it says left/right/clockwise, the side of the motion
// (the subject's own left/right). procedural.h.
#include <fmt/format.h>

#include <algorithm>
#include <string>
#include <vector>

#include "data/procedural_internal.h"

namespace m23::data {

using namespace proc;

namespace {

std::string count_word(int n) {
  static const char* w[] = {"zero",        "once",       "twice",     "three times",
                            "four times",  "five times", "six times", "seven times",
                            "eight times", "nine times", "ten times"};
  return n >= 0 && n <= 10 ? w[n] : fmt::format("{} times", n);
}
std::string number_word(int n) {
  static const char* w[] = {"zero", "one",   "two",   "three", "four", "five",
                            "six",  "seven", "eight", "nine",  "ten"};
  return n >= 0 && n <= 10 ? w[n] : fmt::format("{}", n);
}

// Fills {S} (subject, sentence start) and {P} (possessive) for one drawn subject.
std::string fill(std::string s, Rng& r) {
  static const std::vector<std::pair<std::string, std::string>> subjects = {
      {"a person", "their"}, {"a man", "his"},           {"someone", "their"},   {"the person", "their"},
      {"a woman", "her"},    {"the man", "his"},         {"the human", "their"}, {"the woman", "her"},
      {"a human", "their"},  {"the individual", "their"}};
  const auto& [subj, poss] = r.pick(subjects);
  for (size_t at; (at = s.find("{S}")) != std::string::npos;) s.replace(at, 3, subj);
  for (size_t at; (at = s.find("{P}")) != std::string::npos;) s.replace(at, 3, poss);
  // Collapse double spaces from empty slots, drop a space before punctuation, capitalise sometimes.
  std::string o;
  for (char c : s) {
    if (c == ' ' && (o.empty() || o.back() == ' ')) continue;
    if ((c == '.' || c == ',') && !o.empty() && o.back() == ' ') o.pop_back();
    o += c;
  }
  while (!o.empty() && o.back() == ' ') o.pop_back();
  if (r.chance(0.5) && !o.empty() && o[0] >= 'a' && o[0] <= 'z') o[0] = static_cast<char>(o[0] - 'a' + 'A');
  if (r.chance(0.7) && o.back() != '.') o += '.';
  return o;
}

std::string side_word(Side s) { return s == Side::Left ? "left" : "right"; }

std::vector<std::string> templates(const Params& p, Rng& r) {
  std::vector<std::string> t;
  const double v = p.speed;
  const bool walk = p.family == Family::Walk, jog = p.family == Family::Jog;
  switch (p.family) {
    case Family::Walk:
    case Family::Jog:
    case Family::Run: {
      std::string verb = walk ? "walks" : jog ? "jogs" : "runs";
      std::string ing = walk ? "walking" : jog ? "jogging" : "running";
      std::string adv;
      if (walk)
        adv = v < 1.15   ? r.pick(std::vector<std::string>{"slowly", "at a slow pace", "leisurely"})
              : v > 1.35 ? r.pick(std::vector<std::string>{"quickly", "briskly", "at a fast pace"})
                         : r.pick(std::vector<std::string>{"", "steadily", "at a normal pace"});
      if (jog) adv = v < 2.3 ? "slowly" : v > 2.7 ? "quickly" : "";
      if (p.family == Family::Run)
        adv = v > 4.0 ? r.pick(std::vector<std::string>{"fast", "very quickly"}) : "";
      if (p.direction == Direction::Backward) adv = v < 0.8 && walk ? "slowly" : "";
      std::string dir;
      switch (p.direction) {
        case Direction::Forward:
          dir = r.pick(std::vector<std::string>{"forward", "straight ahead", "forwards"});
          break;
        case Direction::Backward:
          dir = r.pick(std::vector<std::string>{"backward", "backwards"});
          break;
        case Direction::Left:
          dir = r.pick(std::vector<std::string>{"sideways to the left", "to {P} left sideways"});
          break;
        case Direction::Right:
          dir = r.pick(std::vector<std::string>{"sideways to the right", "to {P} right sideways"});
          break;
        case Direction::CircleLeft:
          dir = r.pick(std::vector<std::string>{"in a circle to the left", "in a counterclockwise circle",
                                                "around in a circle to the left"});
          break;
        case Direction::CircleRight:
          dir = r.pick(std::vector<std::string>{"in a circle to the right", "in a clockwise circle",
                                                "around in a circle to the right"});
          break;
      }
      const bool circle = p.direction == Direction::CircleLeft || p.direction == Direction::CircleRight;
      const std::string lr =
          p.direction == Direction::Left || p.direction == Direction::CircleLeft ? "left" : "right";
      if (p.transition == Transition::Stop) {
        t = {"{S} " + verb + " forward and then stops.",
             "{S} " + verb + " " + adv + " forward, then comes to a stop.",
             "{S} is " + ing + " forward and stops.",
             "{S} " + verb + " ahead for a while and then stands still."};
      } else if (p.transition == Transition::TurnLeft || p.transition == Transition::TurnRight) {
        const std::string tw = p.transition == Transition::TurnLeft ? "left" : "right";
        t = {"{S} " + verb + " forward and then turns " + tw + ".",
             "{S} " + verb + " straight, then turns to the " + tw + " and keeps " + ing + ".",
             "{S} is " + ing + " forward and makes a " + tw + " turn.",
             "{S} " + verb + " " + adv + " and turns " + tw + " while " + ing + "."};
      } else if (circle) {
        t = {"{S} " + verb + " " + dir + ".", "{S} " + verb + " " + adv + " " + dir + ".",
             "{S} is " + ing + " " + dir + ".",
             "{S} " + verb + " in a full circle, turning to the " + lr + ".",
             "{S} " + verb + " around in a loop to the " + lr + "."};
      } else if (walk && (p.direction == Direction::Left || p.direction == Direction::Right)) {
        t = {"{S} walks " + dir + ".", "{S} sidesteps to the " + lr + ".",
             "{S} steps sideways to the " + lr + ".", "{S} side steps " + adv + " to the " + lr + ".",
             "{S} is walking sideways to the " + lr + "."};
      } else {
        t = {"{S} " + verb + " " + dir + " " + adv + ".", "{S} is " + ing + " " + dir + ".",
             "{S} " + verb + " " + adv + " " + dir + ".", "{S} " + verb + " " + dir + "."};
        if (walk && p.direction == Direction::Forward) t.push_back("{S} takes several steps forward.");
        if (walk && p.start_standing) t.push_back("{S} starts walking " + dir + ".");
        if (walk && p.direction == Direction::Backward) t.push_back("{S} steps backward.");
        if (p.family == Family::Run && v > 4.0) t.push_back("{S} sprints " + dir + ".");
        if (jog && p.direction == Direction::Forward) t.push_back("{S} jogs at an easy pace.");
      }
      break;
    }
    case Family::TurnAround: {
      const std::string s = side_word(p.side);
      t = {"{S} turns around.", "{S} turns around to the " + s + ".",
           "{S} turns 180 degrees to {P} " + s + ".",
           "{S} stands and then turns around to face the other way.",
           "{S} turns to the " + s + " until facing backward."};
      break;
    }
    case Family::Stand:
      if (p.variant == 1)
        t = {"{S} stands and looks around.", "{S} stands in place looking from side to side.",
             "{S} is standing and turns {P} head to look around.",
             "{S} stands still and glances to both sides."};
      else
        t = {"{S} stands still.", "{S} stands in place.", "{S} is standing and shifting {P} weight.",
             "{S} stands idle."};
      break;
    case Family::Squat: {
      const std::string deep = p.amplitude > 0.6 ? "deep " : p.amplitude < 0.25 ? "shallow " : "";
      const std::string n = count_word(p.reps);
      t = {"{S} squats " + n + ".",
           "{S} does " +
               (p.reps == 1 ? std::string("a ") + deep + "squat"
                            : number_word(p.reps) + " " + deep + "squats") +
               ".",
           "{S} squats down and stands back up" + (p.reps > 1 ? " " + n : "") + ".",
           "{S} performs " + deep + "squats with {P} arms held forward."};
      break;
    }
    case Family::Crouch:
      if (p.variant == 1)
        t = {"{S} crouches down and then stands back up.", "{S} crouches low and rises again.",
             "{S} goes into a crouch and stands up."};
      else
        t = {"{S} crouches down.", "{S} crouches low and stays down.", "{S} crouches and remains crouched."};
      t.push_back("{S} bends {P} knees and crouches.");
      break;
    case Family::Kick: {
      const std::string s = side_word(p.side), n = count_word(p.reps);
      t = {"{S} kicks with {P} " + s + " leg.",
           "{S} kicks forward with the " + s + " foot" + (p.reps > 1 ? " " + n : "") + ".",
           "{S} does a " + s + " front kick.", "{S} kicks " + n + " with the " + s + " leg.",
           "{S} lifts {P} " + s + " leg and kicks forward."};
      break;
    }
    case Family::Punch:
      if (p.side == Side::Both)
        t = {"{S} punches with both fists.", "{S} throws alternating punches.",
             "{S} punches forward with both hands.",
             "{S} punches left and right " + count_word(p.reps) + "."};
      else {
        const std::string s = side_word(p.side);
        t = {"{S} punches with {P} " + s + " hand.", "{S} throws " + s + " punches.",
             "{S} punches forward with the " + s + " fist.",
             "{S} punches " + count_word(p.reps) + " with {P} " + s + " arm."};
      }
      break;
    case Family::Wave:
      if (p.side == Side::Both)
        t = {"{S} waves with both hands above the head.", "{S} waves both arms over {P} head.",
             "{S} raises both hands and waves.", "{S} waves both hands in the air."};
      else {
        const std::string s = side_word(p.side);
        t = {"{S} waves with {P} " + s + " hand.", "{S} raises the " + s + " hand above the head and waves.",
             "{S} waves hello with the " + s + " hand.", "{S} waves {P} " + s + " arm over {P} head."};
      }
      break;
    case Family::RaiseArms: {
      const bool both = p.side == Side::Both;
      const std::string what = both ? "both arms" : "{P} " + side_word(p.side) + " arm";
      const std::string where = p.variant == 0   ? "above {P} head"
                                : p.variant == 1 ? "out to the sides"
                                                 : "forward";
      t = {"{S} raises " + what + " " + where + ".",
           "{S} lifts " + what + " " + where + " and lowers " + (both ? "them" : "it") + ".",
           "{S} raises " + what + " " + where + " and holds " + (both ? "them" : "it") + " there.",
           "{S} raises " + what + "."};
      break;
    }
    case Family::Bow: {
      const std::string how = p.amplitude > 0.6 ? " deeply" : p.amplitude < 0.25 ? " slightly" : "";
      t = {"{S} bows" + how + ".", "{S} bows forward" + how + " and straightens up.", "{S} takes a bow.",
           "{S} bends forward at the waist in a bow."};
      break;
    }
    case Family::Clap:
      if (p.variant == 1)
        t = {"{S} claps {P} hands above {P} head.", "{S} raises {P} hands and claps overhead.",
             "{S} claps overhead " + count_word(p.reps) + "."};
      else
        t = {"{S} claps {P} hands.", "{S} claps " + count_word(p.reps) + " in front of {P} chest.",
             "{S} is clapping.", "{S} claps {P} hands together repeatedly."};
      break;
    case Family::Jump: {
      const std::string high = p.amplitude > 0.7 ? " high" : "";
      const std::string n = count_word(p.reps);
      if (p.distance > 0)
        t = {"{S} jumps forward" + std::string(p.reps > 1 ? " " + n : "") + ".",
             "{S} does a standing long jump.",
             "{S} jumps forward with both feet" + std::string(p.reps > 1 ? " " + n : "") + ".",
             "{S} crouches and jumps ahead."};
      else
        t = {"{S} jumps" + high + " in place.",
             "{S} jumps up and down" + std::string(p.reps > 1 ? " " + n : "") + ".",
             "{S} jumps straight up" + high + ".", "{S} crouches and jumps" + high + " " + n + "."};
      break;
    }
    case Family::Hop: {
      const std::string s = side_word(p.side);
      const std::string fwd = p.distance > 0 ? " forward" : " in place";
      t = {"{S} hops on {P} " + s + " leg.", "{S} hops" + fwd + " on the " + s + " foot.",
           "{S} hops on one leg, the " + s + " one.",
           "{S} hops " + count_word(p.reps) + " on {P} " + s + " foot."};
      break;
    }
    case Family::JumpingJacks:
      t = {"{S} does jumping jacks.", "{S} does " + number_word(p.reps) + " jumping jacks.",
           "{S} performs jumping jacks, arms over the head.", "{S} is doing jumping jacks in place."};
      break;
  }
  return t;
}

}  // namespace

std::vector<Caption> make_captions(const Params& p, uint64_t seed, uint64_t index) {
  Rng r(seed, index | (uint64_t{1} << 63));  // a substream of its own, apart from the parameters
  std::vector<std::string> t = templates(p, r);
  // Draw distinct captions (a random order, then the first n distinct).
  for (size_t i = t.size(); i > 1; --i)
    std::swap(t[i - 1], t[static_cast<size_t>(r.integer(0, static_cast<int>(i) - 1))]);
  const size_t n = std::min<size_t>(t.size(), static_cast<size_t>(r.integer(3, 5)));
  std::vector<Caption> out;
  std::vector<std::string> seen;
  for (const std::string& s : t) {
    if (out.size() == n) break;
    std::string c = fill(s, r);
    std::string low = c;
    for (char& ch : low) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (!low.empty() && low.back() == '.') low.pop_back();
    if (std::find(seen.begin(), seen.end(), low) != seen.end()) continue;
    seen.push_back(low);
    out.push_back({c, "", 0, 0});
  }
  return out;
}

}  // namespace m23::data
