#pragma once
// m23-data import-penn: Penn Action's 2D keypoints (../shared/data/penn_action: clips.tsv,
// keypoints.npy, visibility.npy; 2,326 clips, 13 joints, pixels, 30 fps assumed) -> the 2D layout
// (data/layout.h) in the penn13 joint set with the SUBJECT'S sides.
//
// Left/right, settled from the data (penn_side_analysis, tests/test_datasets_import.cpp checks it):
// in a clip whose pose_view is "front" the subject faces the camera, so the subject's left
// shoulder/hip appears at LARGER image x than the right one; in a "back" view at smaller x. Over
// every frame with both shoulders and both hips visible, the joint stored as left_shoulder is at
// larger x than the stored right_shoulder in 2.5 % of the 25,108 front frames and in 87.0 % of
// the 18,377 back frames (hips: 2.4 % and 87.0 %), so the stored left_* joints are the subject's
// RIGHT side (back views are less clear-cut because some subjects turn during the clip). The
// "left"/"right" views (23.9 % / 17.6 %) do not tell: in profile the shoulder order in x depends
// on which way the subject faces, not on the side labels. The importer therefore swaps the pairs
// (1<->2, 3<->4, ..., 11<->12; geometry/keypoints.h PennAction::clip with anatomical_sides),
// decided per run from the same count (sides "auto": front < 20 % and back > 80 % for both pairs,
// or the reverse; anything else is refused with the counts).
//
// Confidence = visibility (1 -> 1.0, 0 -> 0.0; the coordinates of invisible joints are the
// annotators' guesses and kept). Captions: several phrasings of the clip's action (15 actions).
// Splits: the dataset's own train flag (train -> train, test -> test), with val carved from train
// by make_splits (a hash of the name). Names are "penn_<clip_id>".
//
// Oddities, counted in the summary, not hidden: 4 jump_rope clips have keypoints beyond their
// stated image size (the stated dimensions look wrong, the points fit the body): KEPT unchanged,
// since clamping would bend the limbs and the layout stores pixels, not a crop. Clips shorter than
// the batcher's shortest crop (40 frames at 30 fps) are kept (the reader's length range decides);
// `min_frames` drops shorter ones if wanted.
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "data/import_common.h"
#include "geometry/keypoints.h"

namespace m23::data {

// Frames (with both shoulders and both hips visible) of each pose_view, and in how many of them
// the STORED left joint is at larger image x than the stored right one.
struct PennSideCount {
  int64_t frames = 0, shoulder_left_larger_x = 0, hip_left_larger_x = 0;
  double shoulder_fraction() const {
    return frames ? static_cast<double>(shoulder_left_larger_x) / frames : 0;
  }
  double hip_fraction() const { return frames ? static_cast<double>(hip_left_larger_x) / frames : 0; }
};
struct PennSideReport {
  std::map<std::string, PennSideCount> by_view;  // "front", "back", "left", "right"
  // +1: the stored names are the subject's sides; -1: they are mirrored; 0: unclear (front and
  // back fractions not both beyond 80 % the same way).
  int verdict() const;
  std::string describe() const;  // one line per view
};
PennSideReport penn_side_analysis(const geometry::PennAction& data);

// The known Penn Action actions (the .mat strings) and their captions (>= 3 each); an unknown
// action is an error naming it.
const std::vector<std::string>& penn_actions();
std::vector<Caption> penn_action_captions(std::string_view action);

// The actions people do as repetitions, one after another: bench_press, jumping_jacks, pullup,
// pushup, situp, squat.
const std::vector<std::string>& penn_repetition_actions();

// How far a clip's last pose is from its first, against the farthest any frame gets from the first:
// poses centred on the hips' midpoint and scaled by the mean hips-to-shoulders distance, the mean
// absolute coordinate difference over the 13 joints. 0: it ends where it starts; about 1: it ends
// at its farthest. A clip that never moves (or has no extent) gives 0. penn13 clips (F >= 2).
double penn_return_ratio(const geometry::KeypointClip& clip);

// The clip played `times` times back to back (times >= 1): each copy after the first leaves out its
// first frame (the pose the previous copy ended in) and is shifted in the image by the hips' drift
// over one copy, so that the person goes on from where the previous copy ended. Confidence copied.
geometry::KeypointClip repeat_repetitions(const geometry::KeypointClip& clip, int64_t times);

// The licence the import records (licence.txt, layout.h), from the data's README in ../shared/data.
inline constexpr const char* kPennLicence =
    "no licence given, research use with citation: Penn Action, W. Zhang, M. Zhu, K. G. Derpanis, From "
    "Actemes to Action, ICCV 2013";

struct PennImportOptions {
  std::string licence = kPennLicence;  // recorded as licence.txt; "" records none
  std::string sides = "auto";          // "auto" (from penn_side_analysis), "stored" (as stored), "swap"
  double val_fraction = 0.1;           // of the train clips
  uint64_t seed = 0;
  int64_t min_frames = 0;  // shorter clips are skipped (counted); 0 keeps all
  // > 0: a clip of a repetition exercise (penn_repetition_actions) that is ONE repetition, ending
  // in the pose it starts with (penn_return_ratio <= repeat_max_return), is played back to back
  // until it lasts at least this many seconds (repeat_repetitions); counted in the summary. Penn's
  // videos of these actions are single repetitions (the median jumping-jacks clip is 30 frames,
  // closed-open-closed), so a model trained on them has never seen a second one.
  double repeat_seconds = 0;
  double repeat_max_return = 0.35;
  bool all_train = false;         // every clip in train (the dataset's test flag ignored), val still carved
  std::vector<std::string> only;  // clip ids to import (empty = all); for tests
  bool progress = false;
};

// `report`, when given, receives the side analysis.
Imported2D import_penn(const std::filesystem::path& dir, const PennImportOptions& options = {},
                       PennSideReport* report = nullptr);

}  // namespace m23::data
