// The lexicon of text::pos_tokens: the vocabulary of motion captions (HumanML3D-style), written
// for this project (not taken from spaCy or any word list). Lists are space-separated so they are
// easy to extend; text/tokenize.h says what the tagger does with them.
#include "text/pos_lexicon.h"

#include <initializer_list>
#include <string_view>

namespace m23::text::detail {
namespace {

template <class F>
void each_word(std::string_view list, F&& f) {
  size_t i = 0;
  while (i < list.size()) {
    while (i < list.size() && (list[i] == ' ' || list[i] == '\n')) ++i;
    size_t j = i;
    while (j < list.size() && list[j] != ' ' && list[j] != '\n') ++j;
    if (j > i) f(list.substr(i, j - i));
    i = j;
  }
}

// Verbs (base forms): locomotion, sports, dance, gestures, daily actions, posture, perception.
constexpr std::string_view kVerbs =
    "walk run jog sprint jump hop skip leap step march stroll stride limp shuffle sneak tiptoe crawl "
    "creep climb descend ascend stumble trip fall slip slide glide roll turn spin rotate twist pivot "
    "circle pace wander strut stomp stamp kick punch hit strike box jab hook uppercut block dodge duck "
    "throw catch toss pitch bowl swing bat serve volley dribble shoot pass tackle kneel squat lunge "
    "crouch bend lean stretch flex extend reach raise lift lower drop hold grab grasp pick put place "
    "carry push pull drag hug wave clap point gesture nod shake beckon salute bow curtsy shrug scratch "
    "rub wipe touch tap pat slap knock stir pour drink eat sip chew wash brush comb sweep mop clean "
    "wipe dance twirl sway bounce wiggle shimmy waltz tango salsa groove swim paddle row stand sit lie "
    "rest sleep wake get rise stand balance wobble stagger recover stop start begin continue keep "
    "repeat return go come move bring take make do use open close look watch see face signal call "
    "cheer celebrate dance play perform exercise train warm stretch cross uncross fold unfold wrap "
    "swat flap flail swipe fling hurl lob tilt cock rock shift transfer jerk wriggle writhe thrust "
    "stab slash fence parry lunge shoot aim fire reload hammer saw cut chop dig shovel rake plant "
    "sweep vacuum iron fold sew knit type write draw paint read pray meditate conduct drum strum "
    "pluck play sing yell shout scream cry laugh smile greet shake stumble injure hurt limp hobble "
    "struggle fight wrestle grapple kick skate ski surf snowboard cycle ride bike drive steer pedal "
    "juggle spin skip hula twerk breakdance moonwalk cartwheel somersault flip handstand vault hurdle "
    "stretch yawn sneeze cough shiver tremble hesitate wait pause prepare assume adopt form mimic "
    "imitate pretend act mime show demonstrate tie lace zip button dress undress wear remove hang "
    "swing climb mount dismount enter exit approach leave avoid follow chase flee escape hide search "
    "check examine inspect lay land launch bounce kick stomp shake shuffle slouch hunch straighten "
    "arch curl uncurl tuck spread clasp interlock cup press hold release let lean support brace pose "
    "freeze stay remain appear seem become feel try want like need put set lay dart dash hurry rush "
    "cross jog trot gallop skid halt bob dip nudge shove elbow knee headbutt stretch";

// Irregular verb forms -> base (regular -s/-ed/-ing forms are found by the suffix rules).
constexpr std::string_view kVerbForms =
    "ran:run running:run began:begin begun:begin beginning:begin threw:throw thrown:throw fell:fall "
    "fallen:fall stood:stand sat:sit sitting:sit lay:lie lain:lie lying:lie took:take taken:take "
    "made:make did:do done:do does:do went:go gone:go goes:go came:come got:get gotten:get getting:get "
    "brought:bring held:hold kept:keep swung:swing swam:swim swum:swim swimming:swim "
    "caught:catch struck:strike hit:hit hitting:hit put:put putting:put set:set setting:set cut:cut "
    "cutting:cut shook:shake shaken:shake rose:rise risen:rise woke:wake woken:wake spun:spin "
    "spinning:spin slid:slide sliding:slide leapt:leap leaped:leap crept:creep knelt:kneel "
    "kneeled:kneel bent:bend lit:light saw:see seen:see drank:drink drunk:drink ate:eat eaten:eat "
    "rode:ride ridden:ride drove:drive driven:drive wore:wear worn:wear hung:hang sang:sing sung:sing "
    "drew:draw drawn:draw wrote:write written:write fought:fight flung:fling dug:dig stuck:stick "
    "shot:shoot sought:seek felt:feel told:tell said:say swept:sweep stepping:step stepped:step "
    "skipping:skip skipped:skip hopping:hop hopped:hop jogging:jog jogged:jog stopping:stop "
    "stopped:stop dropping:drop dropped:drop tripping:trip tripped:trip slipping:slip slipped:slip "
    "clapping:clap clapped:clap grabbing:grab grabbed:grab patting:pat patted:pat tapping:tap "
    "tapped:tap slapping:slap slapped:slap stirring:stir stirred:stir rubbing:rub rubbed:rub "
    "nodding:nod nodded:nod shrugging:shrug shrugged:shrug hugging:hug hugged:hug flipping:flip "
    "flipped:flip wrapping:wrap wrapped:wrap digging:dig chopping:chop chopped:chop strutting:strut "
    "strutted:strut jabbing:jab jabbed:jab bobbing:bob bobbed:bob dipping:dip dipped:dip "
    "planning:plan shuffling:shuffle dancing:dance";

// Nouns (singular): body parts, people, objects, places, shapes, movements as nouns.
constexpr std::string_view kNouns =
    "man woman person guy girl boy child kid lady gentleman figure character human individual "
    "someone dancer athlete player boxer fighter soldier zombie robot monkey animal chicken cat dog "
    "body head face neck shoulder arm elbow forearm wrist hand palm finger thumb fist chest torso back "
    "waist hip pelvis stomach belly abdomen butt bottom leg thigh knee shin calf ankle foot heel "
    "toe side front spine lap chin mouth nose ear eye hair forehead cheek lip tongue "
    "ground floor wall door table chair seat bench bed couch sofa stair staircase step ladder "
    "ball bat racket club stick rope box cup glass bottle phone book object item thing something "
    "weight dumbbell bar rail railing pole line circle square path road street direction way distance "
    "place spot position pose posture stance motion movement action gesture pattern shape figure "
    "walk run jog jump hop skip leap step kick punch hit strike turn spin twist swing throw catch "
    "pitch shot serve dance move stretch squat lunge crouch bow wave clap nod shake push pull lift "
    "balance rest stop start pause time second minute moment beat rhythm music song "
    "tennis golf baseball basketball football soccer volleyball boxing karate kungfu yoga exercise "
    "workout routine warmup jumping jack pushup situp burpee plank cartwheel "
    "somersault handstand flip split salsa waltz tango ballet hiphop jazz zigzag slope hill "
    "air sky water pool obstacle hurdle target enemy opponent partner friend crowd audience stage "
    "room house kitchen window car bike bicycle horse skateboard ski board instrument guitar violin "
    "drum piano microphone sword knife gun bow arrow shield hammer broom mop brush towel hat shirt "
    "shoe sock jacket coat pants bag backpack tray plate food bowl spoon fork key letter paper "
    "pen card present gift flag sign signal cross mark tpose apose attention stretch balance level "
    "height length speed pace manner style fashion half quarter part rest end middle center centre "
    "corner edge top bottom surface beam rope tightrope ledge platform step crawl kneel limp march "
    "stroll sprint dash trot gallop hug salute shrug point tap pat slap scratch rub wipe sip bite "
    "drink meal breakfast lunch dinner counterclockwise clockwise circle semicircle arc loop lap "
    "round set rep repetition series sequence combination combo pair couple bunch "
    "lot few number amount degree angle";

// Irregular plurals -> singular.
constexpr std::string_view kNounForms =
    "feet:foot teeth:tooth men:man women:woman people:person children:child knives:knife "
    "shelves:shelf wolves:wolf halves:half calves:calf lives:life leaves:leaf mice:mouse geese:goose "
    "hips:hip toes:toe eyes:eye shoes:shoe steps:step times:time jacks:jack pushups:pushup "
    "situps:situp splits:split seconds:second degrees:degree";

constexpr std::string_view kAdjectives =
    "left right big small large little tiny huge long short tall high low fast quick slow rapid "
    "steady gentle soft hard heavy light strong weak wide narrow straight curved round circular "
    "diagonal vertical horizontal upright sideways forward backward upward downward inward outward "
    "happy sad angry excited nervous scared afraid tired exhausted drunk injured hurt calm relaxed "
    "confident proud careful cautious casual energetic lazy elegant graceful clumsy awkward "
    "aggressive playful silly funny crazy wild dramatic exaggerated subtle brief full half whole "
    "entire complete several many few much more most other another same different new old first "
    "second third last next previous final initial original opposite both each every various single "
    "double triple multiple common normal regular usual standard natural strange weird odd good bad "
    "great nice fine ready able unable still stationary static open closed tight loose flat level "
    "deep shallow steep upper lower front rear back inner outer middle central near far close "
    "distant top bottom overhead extended bent folded crossed raised lowered clenched outstretched "
    "athletic sporty rhythmic repetitive continuous alternating consecutive quick brisk leisurely "
    "sluggish swift hurried frantic limp stiff rigid flexible balanced unbalanced unsteady shaky "
    "wobbly zigzag counterclockwise clockwise overhand underhand sidearm confused surprised frightened "
    "startled shocked bored annoyed frustrated depressed worried anxious sneaky stealthy joyful cheerful "
    "gleeful upset furious hesitant determined drowsy sleepy dizzy sore";

constexpr std::string_view kAdverbs =
    "forward forwards backward backwards back sideways sideway upward upwards downward downwards "
    "inward outward ahead behind around away aside apart together up down out off over across along "
    "through about again once twice thrice then now still also too very really quite rather almost "
    "just only even further farther far fast slow slowly quickly rapidly fast hard softly gently "
    "carefully cautiously casually lightly heavily steadily briefly continuously repeatedly "
    "alternately simultaneously immediately suddenly finally eventually afterwards afterward later "
    "first next here there where when how else instead maybe perhaps probably clockwise "
    "counterclockwise straight high low upright overhead underneath beneath outside inside home "
    "backwards diagonally slightly halfway midway together onward onwards along overhand underhand "
    "sidearm";

}  // namespace

const PosLexicon& pos_lexicon() {
  static const PosLexicon lexicon = [] {
    PosLexicon x;
    const auto fixed = [&](std::string_view tag, std::string_view words) {
      each_word(words, [&](std::string_view w) { x.fixed.emplace(std::string(w), std::string(tag)); });
    };
    fixed("DET",
          "a an the this that these those his her its their my your our some any no every each all "
          "both either neither another such what which whose whatever");
    fixed("PRON",
          "he she it they them him i me you we us himself herself itself themselves myself yourself "
          "ourselves something someone somebody anything anyone anybody nothing nobody everything "
          "everyone everybody one who whom whoever hers theirs mine yours ours");
    fixed("ADP",
          "in on at of for with without by from into onto upon toward towards against between among "
          "amongst above below under beneath behind beside besides near past before after during "
          "until till since like unlike within throughout via per than except despite around across "
          "along over through off up down out about");
    fixed("CCONJ", "and or but nor yet plus");
    fixed("SCONJ", "while as if because though although whereas unless whether so");
    fixed("AUX",
          "is are was were be been being am will would shall should can could may might must has "
          "have had having");
    fixed("PART", "to not n't 's");
    fixed("NUM",
          "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen "
          "fifteen sixteen seventeen eighteen nineteen twenty thirty forty fifty hundred");
    fixed("INTJ", "oh hey yes ok okay wow");
    // "one" is a number in motion captions ("one leg", "one hand") far more often than a pronoun.
    x.fixed["one"] = "NUM";
    each_word(kVerbs, [&](std::string_view w) { x.verbs.emplace(w); });
    each_word(kNouns, [&](std::string_view w) { x.nouns.emplace(w); });
    each_word(kAdjectives, [&](std::string_view w) { x.adjectives.emplace(w); });
    each_word(kAdverbs, [&](std::string_view w) { x.adverbs.emplace(w); });
    const auto pairs = [](std::string_view list, std::unordered_map<std::string, std::string>& out) {
      each_word(list, [&](std::string_view p) {
        const size_t colon = p.find(':');
        out.emplace(std::string(p.substr(0, colon)), std::string(p.substr(colon + 1)));
      });
    };
    pairs(kVerbForms, x.verb_forms);
    pairs(kNounForms, x.noun_forms);
    return x;
  }();
  return lexicon;
}

}  // namespace m23::text::detail
