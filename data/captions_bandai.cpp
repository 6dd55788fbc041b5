// Caption phrasings of the Bandai-Namco contents and styles (import_bandai.h bandai_captions).
// Every content's phrasings keep its own verb ("walks", "bows", "kicks", ...) so that a caption
// names the action; every style's words name the manner ("happily", "in a cheerful mood",
// "a cheerful person ..."). Side words are the subject's (retargeting keeps anatomical sides).
#include <fmt/format.h>

#include <map>
#include <set>
#include <string>
#include <vector>

#include "data/import_bandai.h"
#include "tensor/error.h"

namespace m23::data {
namespace {

using Phrases = std::vector<std::string>;

// Verb phrases in the third person, after a subject.
const std::map<std::string, Phrases, std::less<>>& content_phrases() {
  static const std::map<std::string, Phrases, std::less<>> t = {
      {"walk", {"walks forward", "walks straight ahead", "walks along", "walks a few steps forward"}},
      {"run", {"runs forward", "runs straight ahead", "is running forward", "runs along at a steady pace"}},
      {"dash", {"dashes forward", "dashes ahead at full speed", "makes a quick dash forward", "dashes off"}},
      {"walk-back",
       {"walks backwards", "walks backward a few steps", "walks back without turning around",
        "walks in reverse"}},
      {"walk-left",
       {"walks to the left", "walks sideways to the left", "walks toward the left", "walks off to the left"}},
      {"walk-right",
       {"walks to the right", "walks sideways to the right", "walks toward the right",
        "walks off to the right"}},
      {"bow", {"bows", "bows politely", "takes a bow", "bows forward from the waist"}},
      {"bye", {"waves goodbye", "waves a hand to say goodbye", "says goodbye with a wave", "waves bye"}},
      {"byebye",
       {"waves goodbye with both hands", "waves both hands to say bye-bye",
        "waves both arms to say goodbye"}},
      {"guide",
       {"guides someone with a gesture of the arm", "guides the way with an open hand",
        "gestures to guide someone along"}},
      {"call", {"calls out to someone", "calls someone over with a wave", "calls to someone and beckons"}},
      {"respond", {"responds to someone", "responds with a gesture", "responds as if answering a call"}},
      {"punch", {"punches forward", "throws a punch", "punches with a fist"}},
      {"kick", {"kicks forward", "kicks with one leg", "kicks out in front"}},
      {"slash", {"slashes with a sword", "makes a slashing attack with a blade", "slashes through the air"}},
      {"dance-short", {"dances", "dances a short routine", "dances briefly"}},
      {"dance-long", {"dances", "dances a long routine", "dances for a while"}},
      {"raise-up-both-hands",
       {"raises both hands", "raises both hands up high", "raises both arms above the head"}},
      {"raise-up-left-hand",
       {"raises the left hand", "raises the left hand up high", "raises the left arm up"}},
      {"raise-up-right-hand",
       {"raises the right hand", "raises the right hand up high", "raises the right arm up"}},
      {"walk-turn-left",
       {"walks and turns left", "walks forward and turns to the left", "walks, turning left"}},
      {"walk-turn-right",
       {"walks and turns right", "walks forward and turns to the right", "walks, turning right"}},
      {"wave-both-hands", {"waves both hands", "waves with both arms", "waves both hands in the air"}},
      {"wave-left-hand",
       {"waves the left hand", "waves with the left arm", "waves the left hand in the air"}},
      {"wave-right-hand",
       {"waves the right hand", "waves with the right arm", "waves the right hand in the air"}},
  };
  return t;
}

struct StyleWords {
  Phrases adverbs;     // after the verb phrase: "happily"
  Phrases clauses;     // after the verb phrase: "in a cheerful mood"
  Phrases adjectives;  // before "person": "cheerful"
};

const std::map<std::string, StyleWords, std::less<>>& style_words() {
  static const std::map<std::string, StyleWords, std::less<>> t = {
      {"normal",
       {{"normally", "in a normal way"},
        {"in an ordinary manner", "with a normal, relaxed posture"},
        {"ordinary", "relaxed"}}},
      {"happy",
       {{"happily", "cheerfully", "joyfully"},
        {"in a cheerful mood", "with a happy air", "looking happy"},
        {"happy", "cheerful", "joyful"}}},
      {"sad",
       {{"sadly", "gloomily", "sorrowfully"},
        {"in a sad mood", "looking downcast", "with a heavy heart"},
        {"sad", "gloomy", "sorrowful"}}},
      {"angry",
       {{"angrily", "furiously"},
        {"in an angry mood", "looking annoyed", "in a fit of anger"},
        {"angry", "furious", "irritated"}}},
      {"proud",
       {{"proudly", "with pride"},
        {"with a proud posture", "with the chest held high", "full of pride"},
        {"proud", "self-assured"}}},
      {"not-confident",
       {{"timidly", "hesitantly", "unconfidently"},
        {"without confidence", "in an unsure way", "looking insecure"},
        {"timid", "hesitant", "insecure"}}},
      {"masculinity",
       {{"in a masculine way", "in a manly way"},
        {"with a masculine attitude", "with broad, manly movements"},
        {"masculine", "manly"}}},
      {"masculine",
       {{"in a masculine way", "in a manly way"},
        {"with a masculine attitude", "with broad, manly movements"},
        {"masculine", "manly"}}},
      {"feminine",
       {{"in a feminine way", "gracefully"},
        {"with feminine, graceful movements", "in a ladylike manner"},
        {"feminine", "graceful"}}},
      {"childish",
       {{"childishly", "playfully"},
        {"like a small child", "in a childish manner"},
        {"childish", "playful"}}},
      {"old",
       {{"slowly and stiffly", "feebly"},
        {"like an elderly person", "as an old person would"},
        {"old", "elderly"}}},
      {"elderly",
       {{"slowly and stiffly", "feebly"},
        {"like an elderly person", "as an old person would"},
        {"elderly", "old"}}},
      {"tired",
       {{"wearily", "tiredly", "sluggishly"},
        {"as if exhausted", "looking tired"},
        {"tired", "exhausted", "weary"}}},
      {"exhausted",
       {{"wearily", "sluggishly"},
        {"as if exhausted", "looking completely worn out"},
        {"exhausted", "weary"}}},
      {"active",
       {{"energetically", "actively", "vigorously"},
        {"full of energy", "with lively movements"},
        {"energetic", "active", "lively"}}},
      {"youthful",
       {{"youthfully", "with youthful energy"},
        {"in a youthful way", "like a young person"},
        {"youthful", "young"}}},
      {"musical",
       {{"theatrically", "rhythmically"},
        {"like a musical performer", "as if on stage in a musical"},
        {"theatrical", "showy"}}},
      {"giant",
       {{"heavily", "ponderously"},
        {"like a giant", "with huge, heavy movements", "as if they were a giant"},
        {"giant", "huge"}}},
      {"chimpira",
       {{"with a swagger", "in a swaggering way"},
        {"like a street thug", "like a petty hoodlum", "with a thuggish attitude"},
        {"swaggering", "thuggish"}}},
  };
  return t;
}

const Phrases kSubjects = {"a person", "someone", "the person", "a figure"};

std::string article(const std::string& word) {
  return std::string(word.find_first_of("aeiou") == 0 ? "an " : "a ") + word;
}

const std::string& pick(const Phrases& p, uint64_t h, uint64_t k) {
  return p[static_cast<size_t>((h + k) % p.size())];
}

}  // namespace

const std::vector<std::string>& bandai_contents() {
  static const std::vector<std::string> v = [] {
    std::vector<std::string> r;
    for (const auto& [k, _] : content_phrases()) r.push_back(k);
    return r;
  }();
  return v;
}

const std::vector<std::string>& bandai_styles() {
  static const std::vector<std::string> v = [] {
    std::vector<std::string> r;
    for (const auto& [k, _] : style_words()) r.push_back(k);
    return r;
  }();
  return v;
}

std::vector<Caption> bandai_captions(std::string_view dataset, std::string_view content,
                                     std::string_view style, std::string_view name) {
  const auto c = content_phrases().find(content);
  M23_CHECK(c != content_phrases().end(), "bandai_captions: {}: unknown content '{}'", name, content);
  const auto s = style_words().find(style);
  M23_CHECK(s != style_words().end(), "bandai_captions: {}: unknown style '{}'", name, style);
  // Dataset-2 has only "normal" takes, its baseline: no style words at all.
  const bool plain = dataset == "dataset-2" && style == "normal";
  const uint64_t h = name_hash(name, 0x6361707469);
  const uint64_t hs = h >> 8, ha = h >> 16, hc = h >> 24;
  std::vector<std::string> texts;
  std::set<std::string> seen;
  auto add = [&](std::string t) {
    if (seen.insert(t).second) texts.push_back(std::move(t));
  };
  const Phrases& verbs = c->second;
  for (uint64_t k = 0; k < 8 && texts.size() < 4; ++k) {
    const std::string& verb = pick(verbs, h, k);
    const std::string& subj = pick(kSubjects, hs, k);
    if (plain) {
      add(fmt::format("{} {}.", subj, verb));
      continue;
    }
    const StyleWords& w = s->second;
    switch (k % 3) {
      case 0:
        add(fmt::format("{} {} {}.", subj, verb, pick(w.adverbs, ha, k)));
        break;
      case 1:
        add(fmt::format("{} {} {}.", subj, verb, pick(w.clauses, hc, k)));
        break;
      default:
        add(fmt::format("{} person {}.", article(pick(w.adjectives, ha, k)), verb));
        break;
    }
  }
  std::vector<Caption> out;
  for (auto& t : texts) out.push_back(Caption{std::move(t), "", 0, 0});
  return out;
}

}  // namespace m23::data
