#pragma once
// m23-data import-amc: a directory tree of Acclaim ASF/AMC motion (HDM05, CMU) -> the HumanML3D 3D
// layout (data/layout.h).
//
// Files: every *.amc under the tree (recursively, sorted by path) is paired with a skeleton: the
// *.asf in its own directory or the nearest parent directory whose stem followed by "_" starts the
// AMC's stem (HDM05: HDM_bd.asf for HDM_bd_squat1Reps_001_120.amc; CMU: 01.asf for 01_02.amc),
// or the only *.asf of that directory. No match is an error naming the AMC.
// Motion: geometry/amc.h reads both (bone ends in metres, Y up: HDM05 and CMU share the Acclaim
// units "length 0.45" = 1/0.45 inch), retarget.h's "cmu" (= "hdm05") map takes them to SMPL-22 in
// HumanML3D's conventions, resample.h takes `source_fps` (120: CMU and HDM05 record at 120 fps;
// AMC files store no rate) to 20 fps. Clips over 10 s are split into segments as import_bandai does.
//
// Captions, in this order of precedence:
//   1. a labels file (--labels FILE), TSV: `KEY<TAB>caption[<TAB>caption ...]`, '#' comments and
//      blank lines ignored; KEY is an AMC path relative to the tree ("bd/HDM_bd_squat1Reps_001_120.amc",
//      also without ".amc") or a class name ("squat1Reps"; the HDM05 class of a file is the part of
//      its stem between the actor and the take number). Errors name file:line.
//   2. for HDM05 names without a label, a built-in table of HDM05 class captions (hdm05_class_captions).
//   3. otherwise the clip is unlabelled: an error naming the unlabelled files (and their classes),
//      or, with skip_unlabelled, skipped and counted.
// Clip names are the AMC stems (an error if two files share one).
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "data/import_common.h"

namespace m23::data {

// The HDM05 class in an AMC stem "HDM_<actor>_<class>_<take>[_<fps>]", e.g.
// "HDM_bd_kickLFront1Reps_001_120" -> "kickLFront1Reps"; "" when the stem is not of that form.
std::string hdm05_class(std::string_view amc_stem);

// Built-in captions of an HDM05 class (3 each), empty for a class the table lacks. A class is a
// base motion, then optionally a count with a unit and a starting side ("kickLFront" "1" "Reps",
// "jogLeftCircle" "4" "Steps" "Rstart", "hopBothLegs" "2" "hops"); the count and side fill in
// "twice", "four steps", "starting with the right foot". captions_hdm05.cpp has the ~60 bases of
// HDM05's cut classes (walking, jogging, kicks, punches, hops, squats, sitting, throwing, ...).
std::vector<std::string> hdm05_class_captions(std::string_view hdm05_class);

// key -> captions, from a labels file (see above).
using AmcLabels = std::map<std::string, std::vector<std::string>, std::less<>>;
AmcLabels read_amc_labels(const std::filesystem::path& file);
AmcLabels parse_amc_labels(std::string_view text, std::string_view source);

// The licence the import records (licence.txt, layout.h), from the data's README in ../shared/data.
inline constexpr const char* kHdm05Licence =
    "CC BY-SA 3.0 (attribution, share-alike): HDM05, M. Mueller, T. Roeder, M. Clausen, B. Eberhardt, B. "
    "Krueger, A. Weber, Documentation Mocap Database HDM05, 2007";

struct AmcImportOptions {
  std::string licence = kHdm05Licence;  // recorded as licence.txt; "" records none
  std::filesystem::path labels;         // empty = none
  bool skip_unlabelled = false;
  double source_fps = 120, fps = 20;
  double max_seconds = 10;
  double val_fraction = 0.1, test_fraction = 0.1;
  uint64_t seed = 0;
  bool progress = false;
};

// An AMC file of the tree with its skeleton and captions.
struct AmcEntry {
  std::filesystem::path amc, asf;
  std::string relative;  // AMC path relative to the tree, '/' separated
  std::string name;      // the AMC stem
  std::vector<std::string> captions;
};

// Walks the tree and resolves skeletons and captions (no motion is read). `unlabelled` receives
// the entries without captions (the caller decides: error or skip).
std::vector<AmcEntry> find_amc_entries(const std::filesystem::path& tree, const AmcLabels& labels,
                                       std::vector<AmcEntry>* unlabelled);

Imported3D import_amc(const std::filesystem::path& tree, const AmcImportOptions& options = {});

}  // namespace m23::data
