#pragma once
// The two dataset layouts on disk, shared by the importers, the procedural generator, the batcher
// and `m23-data stats`.
//
// 3D: HumanML3D's layout (SPEC §9), so that real HumanML3D loads unchanged and ours load in its code:
//   new_joints/NAME.npy      (F, 22, 3) f32, SMPL-22, metres, y up, 20 fps
//   new_joint_vecs/NAME.npy  (F − 1, 263) f32, geometry/humanml3d.h joints_to_features of new_joints
//   texts/NAME.txt           one caption per line: `caption#tokens#start#end` (start/end in seconds;
//                            0#0 = the whole clip, otherwise frames [int(start·20), int(end·20)))
//   train.txt val.txt test.txt all.txt   names, one per line
//   Mean.npy Std.npy         (263,) over the train split's feature rows (HumanML3D's
//                            cal_mean_variance: Std averaged within each feature block)
// Differences from HumanML3D's own files, by design: our new_joints are the clip's joints as given
// (resampled to 20 fps), not the positions recovered from the features, so they round-trip to
// float precision and have one frame more than new_joint_vecs (HumanML3D's two have the same count).
// Readers take either.
//
// 2D: keypoints2d/NAME.npy (F, J, 2) f32, confidence/NAME.npy (F, J) f32 in [0, 1], meta.json
// {"format": "m23-keypoints2d", "joint_set": "penn13", "fps": 30, "clips": N}, texts/ and the split
// files as above (one joint set and one frame rate per dataset).
//
// Either layout may hold licence.txt: the data's licence, one line (the importers write it from the
// source's README; m23-train records it in every model trained on the data, so the licence travels
// with the model). A dataset without it has no recorded licence.
//
// Writers refuse an existing non-empty directory and build the dataset in a temporary sibling
// directory that is renamed into place at the end, so a failed write leaves nothing behind.
// Readers report every problem as an m23::Error naming the file (and line for texts).
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/frame_array.h"
#include "geometry/keypoints.h"
#include "tensor/tensor.h"

namespace m23::data {

// One caption of a clip. start/end in seconds; 0, 0 = the whole clip. tokens: HumanML3D's
// `word/POS ...` field; "" is filled by text::pos_tokens when written.
struct Caption {
  std::string text;
  std::string tokens;
  double start = 0, end = 0;
};

// joints (F, 22, 3) SMPL-22 metres, HumanML3D conventions (y up, floor 0, frame 0 facing +z), at `fps`.
struct Clip3D {
  std::string name;
  geometry::Positions joints;
  double fps = 20;
  std::vector<Caption> captions;
};

// keypoints: geometry/keypoints.h (xy (F, J, 2), confidence (F, J), joint set, fps).
struct Clip2D {
  std::string name;
  geometry::KeypointClip keypoints;
  std::vector<Caption> captions;
};

struct Splits {
  std::vector<std::string> train, val, test;
};

// Deterministic split by a hash of (name, seed): a name goes to test with probability
// test_fraction, to val with val_fraction, else to train; names keep their input order. A mirrored
// copy "MNAME" goes with NAME when NAME is in the list too (HumanML3D keeps them together), so that
// no mirrored training clip leaks into the test set.
Splits make_splits(const std::vector<std::string>& names, double val_fraction, double test_fraction,
                   uint64_t seed);

// Writes the 3D layout (see above): joints resampled to 20 fps when fps != 20 (geometry/resample.h),
// features by joints_to_features (needs F >= 2 at 20 fps), Mean/Std over the train split (over all
// clips when the train split is empty). Every split name must be one of the clips; all.txt lists
// every clip in input order. Names: [A-Za-z0-9_.-]+, unique.
void write_dataset3d(const std::filesystem::path& dir, const std::vector<Clip3D>& clips,
                     const Splits& splits);

// Writes the 2D layout; every clip must have the same joint set and fps.
void write_dataset2d(const std::filesystem::path& dir, const std::vector<Clip2D>& clips,
                     const Splits& splits);

// licence.txt (see above): writes `licence` (one non-empty line, at most kMaxLicence characters)
// atomically; reads it back, or "" when the directory has none (errors name the file).
inline constexpr size_t kMaxLicence = 1000;
void write_licence(const std::filesystem::path& dir, std::string_view licence);
std::string read_licence(const std::filesystem::path& dir);

// ---- reading ----

struct ReadOptions {
  // Names in the split file whose files are missing: an error naming the file (false) or skipped
  // and counted in ReadReport::missing (true; the real HumanML3D split files list a few clips some
  // copies lack, and ../shared/data/humanml3d_sample has one clip and the full lists).
  bool skip_missing = false;
  // Whole clips with fewer than min_frames or at least max_frames frames (at the layout's fps) are
  // skipped and counted (HumanML3D's loader: 40 <= F < 200). 0 = no limit.
  int64_t min_frames = 0, max_frames = 0;
};

struct ReadReport {
  int64_t listed = 0;                         // names in the split
  int64_t loaded = 0;                         // clips returned
  int64_t missing = 0;                        // skipped for missing files (skip_missing)
  int64_t out_of_range = 0;                   // skipped for their length
  std::vector<std::string> missing_examples;  // the first few missing files
  bool has_texts = false;                     // texts/ exists (without it every clip has no caption)
};

// Whole clips (new_joints + texts), fps 20; real HumanML3D works. `split`: "train", "val", "test",
// "all" (all.txt, or train+val+test when all.txt is absent, as in HumanML3D copies without it) or
// any other NAME with a NAME.txt. Without texts/ every clip has zero captions (a motion-only
// dataset such as ../shared/data/humanml3d_sample); with texts/ a missing NAME.txt is an error.
std::vector<Clip3D> read_clips3d(const std::filesystem::path& dir, std::string_view split = "all");
std::vector<Clip3D> read_clips3d(const std::filesystem::path& dir, std::string_view split,
                                 const ReadOptions& options, ReadReport* report = nullptr);
std::vector<Clip2D> read_clips2d(const std::filesystem::path& dir, std::string_view split = "all");
// meta.json of a 2D dataset: joint set and fps (an unknown joint set is an error naming the file).
struct Meta2D {
  geometry::KeypointSet set = geometry::KeypointSet::Smpl22;
  double fps = 30;
};
Meta2D read_meta2d(const std::filesystem::path& dir);
// The same from meta.json's text (`source` names it in errors).
Meta2D parse_meta2d(const std::string& text, const std::string& source);
std::vector<Clip2D> read_clips2d(const std::filesystem::path& dir, std::string_view split,
                                 const ReadOptions& options, ReadReport* report = nullptr);

// ---- HumanML3D's sub-clip captions ----

struct SubclipOptions {
  int64_t min_frames = 40, max_frames = 200;  // a sub-clip is kept when min <= frames < max
  // HumanML3D's loader drops a clip whose captions are all sub-clip captions (it has no caption for
  // the whole motion). A clip with no captions at all (motion-only data) is kept either way, as a
  // clip with an empty caption list (the batcher gives it the caption "").
  bool keep_uncaptioned = true;
};

struct SubclipReport {
  int64_t whole = 0;             // clips kept whole (with their whole-clip captions)
  int64_t subclips = 0;          // sub-clip entries made
  int64_t skipped_length = 0;    // sub-clip captions whose frame range is outside the length range
  int64_t no_whole_caption = 0;  // whole clips dropped: only sub-clip captions
};

// As HumanML3D's Text2MotionDataset: each caption with start/end other than 0, 0 becomes its own
// clip of frames [int(start·fps), int(end·fps)) named "NAME#first-end" (frames) with that one
// caption (start/end reset to 0); whole clips keep only their whole-clip captions. Deterministic
// names instead of HumanML3D's random letter prefix.
std::vector<Clip3D> expand_subclips(const std::vector<Clip3D>& clips, const SubclipOptions& options = {},
                                    SubclipReport* report = nullptr);

// ---- pieces of the layout, for the stats command and tests ----

// Parses one texts/NAME.txt (errors name `source` and the line). Empty lines are skipped; "nan"
// start/end read as 0 (as HumanML3D's loader does).
std::vector<Caption> parse_captions(std::string_view text, std::string_view source);
std::string format_captions(const std::vector<Caption>& captions);
// The names of a split file (blank lines and surrounding whitespace ignored).
std::vector<std::string> read_split(const std::filesystem::path& dir, std::string_view split);

// HumanML3D's Mean/Std of feature rows (N, 263): per-channel mean; std averaged within each block
// (root yaw velocity, root xz velocity, root height, ric, rotations, velocities, foot contacts),
// then clamped: a block whose std is below kMinStd (a constant channel) gets std 1, so that
// normalising leaves it at 0 instead of dividing by zero or amplifying rounding noise.
inline constexpr double kMinStd = 1e-6;
struct MeanStd {
  Tensor mean, std;  // (263,)
};
MeanStd feature_mean_std(const std::vector<Tensor>& features);

}  // namespace m23::data
