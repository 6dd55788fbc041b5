#pragma once
// m23-data import-bandai: the Bandai-Namco-Research motion dataset (../shared/data/bandai:
// clips.tsv + d1/ d2/ BVH, 30 fps, cm) -> the HumanML3D 3D layout (data/layout.h).
//
// Per clip: geometry/bvh.h reads the BVH, retarget.h maps the Bandai joints to SMPL-22 in
// HumanML3D's conventions (metres, y up, floor 0, frame 0 at the origin facing +z), resample.h
// takes 30 -> 20 fps. Captions are made from the clip's content and style labels (several natural
// phrasings each, chosen by a hash of the clip name: deterministic, and varied across the takes of
// one label pair); dataset-2's only style, "normal", adds no style words.
//
// Long clips are SPLIT into segments under 10 s, NAME_000, NAME_001, ... (import_common.h
// split_long_clip): HumanML3D's clips are <= 10 s, its loader drops clips of 200 frames (10 s at
// 20 fps) or more, its evaluators and Mean/Std assume that range and the batcher's crops are at
// most 300 frames at 30 fps = 10 s. Cropping a 63 s dance at random would give one training
// example per epoch from it; segments give all of it. The 17 d1 takes of 10 s or more become 2–7
// segments each; the labels (one content, one style per take) hold for every segment.
//
// Splits are by clip (a clip's segments stay together), from make_splits on the clip names;
// `holdout_contents` moves every clip of those contents into holdout.txt and out of
// train/val/test (for evaluating on contents the 3D training never saw).
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "data/import_common.h"

namespace m23::data {

// One row of bandai/clips.tsv: file (relative to the folder), dataset ("dataset-1"/"dataset-2"),
// content, style, frames, fps.
struct BandaiClipInfo {
  std::string file, dataset, content, style;
  int64_t frames = 0;
  double fps = 0;
  std::string name() const;  // the file's stem, e.g. "dataset-1_walk_happy_001"
};

// Reads clips.tsv (header "file dataset content style frames fps"); errors name file:line.
std::vector<BandaiClipInfo> read_bandai_clips(const std::filesystem::path& dir);
// The same from the file's text (`source` names it in errors).
std::vector<BandaiClipInfo> parse_bandai_clips(std::string text, const std::string& source);

// The known Bandai contents and styles (every label of labels/*.txt).
const std::vector<std::string>& bandai_contents();
const std::vector<std::string>& bandai_styles();

// Captions of one take (>= 3 distinct, deterministic in `name`): e.g. walk/happy ->
// "a person walks forward happily.", "someone walks along in a cheerful mood.", ...
// An unknown content or style is an error naming it.
std::vector<Caption> bandai_captions(std::string_view dataset, std::string_view content,
                                     std::string_view style, std::string_view name);

// The licence the import records (licence.txt, layout.h), from the data's README in ../shared/data.
inline constexpr const char* kBandaiLicence =
    "CC BY-NC 4.0 (non-commercial use only, attribution required): Bandai-Namco Research Motion Dataset, (c) "
    "2022 Bandai Namco Research Inc.";

struct BandaiImportOptions {
  std::string licence = kBandaiLicence;  // recorded as licence.txt; "" records none
  double fps = 20;                       // output rate (the layout's)
  double max_seconds = 10;               // longer clips are split into segments; <= 0 keeps them whole
  double val_fraction = 0.1, test_fraction = 0.1;
  uint64_t seed = 0;                          // of make_splits
  std::vector<std::string> holdout_contents;  // e.g. {"dance-short", "kick"}; each must be a known content
  std::vector<std::string> only;              // clip names to import (empty = all); for tests
  bool progress = false;
};

// Reads and converts every clip of clips.tsv (in parallel over clips). Any unreadable clip is an
// error naming its file; nothing is skipped silently.
Imported3D import_bandai(const std::filesystem::path& dir, const BandaiImportOptions& options = {});

}  // namespace m23::data
