// Captions of HDM05 motion classes (import_amc.h hdm05_class_captions). Templates per base motion,
// with {times} (" twice", " three times", "" for one repetition), {steps} ("four steps", or
// "a few steps" when the class has no count) and {start} (", starting with the right foot" when
// the class names the starting side). Sides are the subject's, as HDM05's names are.
#include <fmt/format.h>

#include <cctype>
#include <map>
#include <string>
#include <vector>

#include "data/import_amc.h"

namespace m23::data {
namespace {

using T = std::vector<std::string>;

const std::map<std::string, T, std::less<>>& bases() {
  static const std::map<std::string, T, std::less<>> t = {
      {"kickLFront",
       {"a person kicks forward with the left leg{times}.",
        "someone does a front kick with the left foot{times}.",
        "the person kicks straight ahead with the left leg{times}."}},
      {"kickRFront",
       {"a person kicks forward with the right leg{times}.",
        "someone does a front kick with the right foot{times}.",
        "the person kicks straight ahead with the right leg{times}."}},
      {"kickLSide",
       {"a person kicks to the side with the left leg{times}.",
        "someone does a side kick with the left foot{times}.",
        "the person kicks sideways with the left leg{times}."}},
      {"kickRSide",
       {"a person kicks to the side with the right leg{times}.",
        "someone does a side kick with the right foot{times}.",
        "the person kicks sideways with the right leg{times}."}},
      {"punchLFront",
       {"a person punches forward with the left fist{times}.",
        "someone throws a left punch straight ahead{times}.",
        "the person jabs forward with the left arm{times}."}},
      {"punchRFront",
       {"a person punches forward with the right fist{times}.",
        "someone throws a right punch straight ahead{times}.",
        "the person jabs forward with the right arm{times}."}},
      {"punchLSide",
       {"a person punches to the side with the left fist{times}.",
        "someone throws a left punch sideways{times}.", "the person punches out to the left side{times}."}},
      {"punchRSide",
       {"a person punches to the side with the right fist{times}.",
        "someone throws a right punch sideways{times}.", "the person punches out to the right side{times}."}},
      {"squat",
       {"a person squats down and stands back up{times}.", "someone does a squat{times}.",
        "the person bends the knees into a deep squat and rises again{times}."}},
      {"jogLeftCircle",
       {"a person jogs {steps} in a circle to the left{start}.", "someone jogs along a circle, turning left.",
        "the person jogs in a counterclockwise circle."}},
      {"jogRightCircle",
       {"a person jogs {steps} in a circle to the right{start}.",
        "someone jogs along a circle, turning right.", "the person jogs in a clockwise circle."}},
      {"jogOnPlaceStartAir",
       {"a person jogs on the spot for {steps}{start}.", "someone jogs in place.",
        "the person runs on the spot without moving forward."}},
      {"jogOnPlaceStartFloor",
       {"a person jogs on the spot for {steps}{start}.", "someone jogs in place.",
        "the person runs on the spot without moving forward."}},
      {"runOnPlaceStartAir",
       {"a person runs on the spot for {steps}{start}.", "someone runs in place.",
        "the person runs on the spot without moving forward."}},
      {"runOnPlaceStartFloor",
       {"a person runs on the spot for {steps}{start}.", "someone runs in place.",
        "the person runs on the spot without moving forward."}},
      {"walk",
       {"a person walks forward {steps}{start}.", "someone takes {steps} forward.",
        "the person walks straight ahead."}},
      {"walkBackwards",
       {"a person walks backwards {steps}{start}.", "someone takes {steps} backwards.",
        "the person walks backward without turning around."}},
      {"walkLeft",
       {"a person walks sideways to the left {steps}.", "someone sidesteps to the left.",
        "the person steps sideways toward the left."}},
      {"walkRight",
       {"a person walks sideways to the right {steps}.", "someone sidesteps to the right.",
        "the person steps sideways toward the right."}},
      {"walkLeftCrossFront",
       {"a person walks sideways to the left, crossing the legs in front, {steps}.",
        "someone steps to the left crossing one foot over the other.",
        "the person moves left with crossover steps."}},
      {"walkRightCrossFront",
       {"a person walks sideways to the right, crossing the legs in front, {steps}.",
        "someone steps to the right crossing one foot over the other.",
        "the person moves right with crossover steps."}},
      {"walkLeftCircle",
       {"a person walks {steps} in a circle to the left{start}.",
        "someone walks along a circle, turning left.", "the person walks in a counterclockwise circle."}},
      {"walkRightCircle",
       {"a person walks {steps} in a circle to the right{start}.",
        "someone walks along a circle, turning right.", "the person walks in a clockwise circle."}},
      {"walkOnPlace",
       {"a person walks on the spot for {steps}{start}.", "someone walks in place.",
        "the person marches on the spot without moving forward."}},
      {"sneak",
       {"a person sneaks forward {steps}{start}.", "someone creeps forward quietly.",
        "the person tiptoes ahead stealthily."}},
      {"shuffle",
       {"a person shuffles forward {steps}{start}.", "someone shuffles ahead with small steps.",
        "the person drags the feet forward in a shuffle."}},
      {"hopBothLegs",
       {"a person hops on both legs{times}.", "someone jumps forward with both feet together{times}.",
        "the person does a two-footed hop{times}."}},
      {"hopLLeg",
       {"a person hops on the left leg{times}.", "someone hops on the left foot{times}.",
        "the person jumps on one leg, the left{times}."}},
      {"hopRLeg",
       {"a person hops on the right leg{times}.", "someone hops on the right foot{times}.",
        "the person jumps on one leg, the right{times}."}},
      {"jumpingJack",
       {"a person does jumping jacks{times}.", "someone does a jumping jack{times}.",
        "the person jumps, spreading arms and legs and bringing them back together{times}."}},
      {"jumpDown",
       {"a person jumps down from a height.", "someone jumps down to the floor.",
        "the person hops down off a platform."}},
      {"elbowToKnee",
       {"a person touches each elbow to the opposite knee{times}{start}.",
        "someone does elbow-to-knee crunches while standing{times}.",
        "the person brings an elbow down to the opposite raised knee{times}."}},
      {"rotateArmsBothBackward",
       {"a person circles both arms backward{times}.", "someone rotates both arms backwards{times}.",
        "the person swings both arms in backward circles{times}."}},
      {"rotateArmsBothForward",
       {"a person circles both arms forward{times}.", "someone rotates both arms forwards{times}.",
        "the person swings both arms in forward circles{times}."}},
      {"rotateArmsLBackward",
       {"a person circles the left arm backward{times}.", "someone rotates the left arm backwards{times}.",
        "the person swings the left arm in backward circles{times}."}},
      {"rotateArmsLForward",
       {"a person circles the left arm forward{times}.", "someone rotates the left arm forwards{times}.",
        "the person swings the left arm in forward circles{times}."}},
      {"rotateArmsRBackward",
       {"a person circles the right arm backward{times}.", "someone rotates the right arm backwards{times}.",
        "the person swings the right arm in backward circles{times}."}},
      {"rotateArmsRForward",
       {"a person circles the right arm forward{times}.", "someone rotates the right arm forwards{times}.",
        "the person swings the right arm in forward circles{times}."}},
      {"clap",
       {"a person claps the hands{times}.", "someone claps{times}.",
        "the person claps in front of the chest{times}."}},
      {"clapAboveHead",
       {"a person claps the hands above the head{times}.", "someone claps overhead{times}.",
        "the person raises the arms and claps above the head{times}."}},
      {"cartwheelLHandStart",
       {"a person does a cartwheel, left hand first{times}.", "someone turns a cartwheel{times}.",
        "the person cartwheels sideways starting with the left hand{times}."}},
      {"cartwheelRHandStart",
       {"a person does a cartwheel, right hand first{times}.", "someone turns a cartwheel{times}.",
        "the person cartwheels sideways starting with the right hand{times}."}},
      {"depositFloorR",
       {"a person bends down and puts something on the floor with the right hand.",
        "someone places an object on the ground with the right hand.",
        "the person sets something down on the floor using the right hand."}},
      {"depositHighR",
       {"a person puts something on a high shelf with the right hand.",
        "someone reaches up and places an object high with the right hand.",
        "the person sets something down up high using the right hand."}},
      {"depositLowR",
       {"a person puts something down low with the right hand.",
        "someone places an object on a low surface with the right hand.",
        "the person bends and sets something down low using the right hand."}},
      {"depositMiddleR",
       {"a person puts something down at waist height with the right hand.",
        "someone places an object on a table with the right hand.",
        "the person sets something down in front of them using the right hand."}},
      {"grabFloorR",
       {"a person bends down and picks something up from the floor with the right hand.",
        "someone grabs an object off the ground with the right hand.",
        "the person reaches down to the floor and takes something with the right hand."}},
      {"grabHighR",
       {"a person reaches up and grabs something high with the right hand.",
        "someone takes an object from a high shelf with the right hand.",
        "the person stretches the right arm up to grab something."}},
      {"grabLowR",
       {"a person grabs something low with the right hand.",
        "someone takes an object from a low surface with the right hand.",
        "the person bends and picks something up low with the right hand."}},
      {"grabMiddleR",
       {"a person grabs something at waist height with the right hand.",
        "someone takes an object from a table with the right hand.",
        "the person reaches forward and grabs something with the right hand."}},
      {"hitRHandHead",
       {"a person hits their own head with the right hand.", "someone taps the head with the right hand.",
        "the person slaps the top of the head with the right hand."}},
      {"lieDownFloor",
       {"a person lies down on the floor.", "someone gets down and lies on the ground.",
        "the person lowers themselves to lie flat on the floor."}},
      {"sitDownChair",
       {"a person sits down on a chair.", "someone takes a seat on a chair.",
        "the person lowers themselves onto a chair."}},
      {"sitDownFloor",
       {"a person sits down on the floor.", "someone sits on the ground.",
        "the person lowers themselves to sit on the floor."}},
      {"sitDownTable",
       {"a person sits down on a table.", "someone takes a seat on a table.",
        "the person sits on the edge of a table."}},
      {"sitDownKneelTieShoes",
       {"a person kneels down and ties their shoes.", "someone kneels to tie a shoelace.",
        "the person goes down on one knee to tie the shoes."}},
      {"standUpSitChair",
       {"a person stands up from a chair.", "someone gets up out of a chair.",
        "the person rises from sitting on a chair."}},
      {"standUpSitFloor",
       {"a person stands up from sitting on the floor.", "someone gets up off the ground.",
        "the person rises from the floor to standing."}},
      {"standUpSitTable",
       {"a person stands up from sitting on a table.", "someone gets down off a table.",
        "the person rises from sitting on a table."}},
      {"standUpLieFloor",
       {"a person gets up from lying on the floor.", "someone stands up after lying on the ground.",
        "the person rises from lying down to standing."}},
      {"standUpKneelToStand",
       {"a person stands up from kneeling.", "someone gets up off the knees.",
        "the person rises from a kneel to standing."}},
      {"skier",
       {"a person does skier jumps from side to side{times}{start}.",
        "someone jumps sideways like a skier{times}.", "the person hops from one side to the other{times}."}},
      {"staircaseDown",
       {"a person walks down the stairs{start}.", "someone goes down a staircase, {steps}.",
        "the person descends the stairs."}},
      {"staircaseUp",
       {"a person walks up the stairs{start}.", "someone goes up a staircase, {steps}.",
        "the person climbs the stairs."}},
      {"throwBasketball",
       {"a person throws a basketball.", "someone shoots a basketball with both hands.",
        "the person throws a ball up toward a hoop."}},
      {"throwFarR",
       {"a person throws something far with the right hand.",
        "someone throws an object a long way with the right arm.",
        "the person winds up and throws far with the right hand."}},
      {"throwSittingHighR",
       {"a person throws something upward with the right hand while sitting.",
        "someone, seated, throws an object high with the right arm.",
        "the person sits and tosses something up with the right hand."}},
      {"throwSittingLowR",
       {"a person throws something low with the right hand while sitting.",
        "someone, seated, throws an object underhand with the right arm.",
        "the person sits and tosses something low with the right hand."}},
      {"throwStandingHighR",
       {"a person throws something overhand with the right hand.",
        "someone throws an object high with the right arm.",
        "the person stands and throws overhead with the right hand."}},
      {"throwStandingLowR",
       {"a person throws something underhand with the right hand.",
        "someone throws an object low with the right arm.",
        "the person stands and tosses something underhand with the right hand."}},
      {"turnLeft",
       {"a person turns to the left on the spot.", "someone turns around to the left.",
        "the person turns left in place."}},
      {"turnRight",
       {"a person turns to the right on the spot.", "someone turns around to the right.",
        "the person turns right in place."}},
  };
  return t;
}

std::string number_word(int64_t n) {
  static const char* w[] = {"zero", "one",   "two",   "three", "four", "five",
                            "six",  "seven", "eight", "nine",  "ten"};
  return n >= 0 && n <= 10 ? w[n] : std::to_string(n);
}

void replace_all(std::string& s, std::string_view key, const std::string& value) {
  for (size_t p = s.find(key); p != std::string::npos; p = s.find(key, p + value.size()))
    s.replace(p, key.size(), value);
}

}  // namespace

std::vector<std::string> hdm05_class_captions(std::string_view cls) {
  // base = up to the first digit; then the count, the unit and the starting side.
  size_t d = 0;
  while (d < cls.size() && !std::isdigit(static_cast<unsigned char>(cls[d]))) ++d;
  std::string_view base = cls.substr(0, d), rest = cls.substr(d);
  int64_t count = 0;
  size_t k = 0;
  while (k < rest.size() && std::isdigit(static_cast<unsigned char>(rest[k])))
    count = count * 10 + (rest[k++] - '0');
  rest = rest.substr(k);
  std::string unit;
  for (std::string_view u : {"Reps", "Steps", "hops"})
    if (rest.substr(0, u.size()) == u) {
      unit = u;
      rest = rest.substr(u.size());
    }
  std::string start;
  if (!rest.empty()) {
    if (rest[0] == 'L')
      start = rest.find("elbow") != std::string_view::npos ? ", left elbow first"
                                                           : ", starting with the left foot";
    else if (rest[0] == 'R')
      start = rest.find("elbow") != std::string_view::npos ? ", right elbow first"
                                                           : ", starting with the right foot";
    else
      return {};  // an unknown suffix: not a class this table describes
  }
  const auto it = bases().find(base);
  if (it == bases().end()) return {};
  const std::string times = count <= 1 || unit == "Steps" ? ""
                            : count == 2                  ? std::string(" twice")
                                                          : fmt::format(" {} times", number_word(count));
  const std::string steps = unit == "Steps" || (unit.empty() && count > 0)
                                ? fmt::format("{} {}", number_word(count), count == 1 ? "step" : "steps")
                                : "a few steps";
  std::vector<std::string> out;
  for (std::string s : it->second) {
    replace_all(s, "{times}", times);
    replace_all(s, "{steps}", steps);
    replace_all(s, "{start}", start);
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace m23::data
