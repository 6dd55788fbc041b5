#pragma once
// Pieces shared by the dataset importers (import_bandai, import_amc, import_penn, synth2d): the
// summary line every command ends with, an OpenMP loop over clips that reports errors (and
// progress) from the threads, splitting long clips into HumanML3D-sized segments, and writing an
// imported dataset (through the directory stager, data/stager.h).
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "data/layout.h"
#include "tensor/error.h"

namespace m23::data {

// A bad value of one field of an importer's options: what() is "OP: OPTION: PROBLEM" (OPTION the
// options struct's field, e.g. "sides"). The libraries never name command-line flags; a tool
// catches this and says which of its flags set the option (apps/data/cmd_import.cpp).
class OptionError : public Error {
 public:
  OptionError(std::string op, std::string option, std::string problem)
      : Error(op + ": " + option + ": " + problem),
        op_(std::move(op)),
        option_(std::move(option)),
        problem_(std::move(problem)) {}
  const std::string& op() const { return op_; }
  const std::string& option() const { return option_; }
  const std::string& problem() const { return problem_; }

 private:
  std::string op_, option_, problem_;
};

// What an import produced: clips, frames and hours of motion, and the clips skipped (or kept
// with a remark) by reason. `line(op)` is the one-line summary printed at the end of a command.
struct ImportSummary {
  int64_t clips = 0, frames = 0;
  double motion_seconds = 0;               // sum over clips of frames / fps
  std::map<std::string, int64_t> skipped;  // reason -> clips not imported
  std::map<std::string, int64_t>
      remarks;  // reason -> clips imported with a remark (e.g. "split into segments")
  double wall_seconds = 0;
  std::string line(std::string_view op) const;
};

// An imported dataset before it is written. `holdout` (3D only) lists clips kept out of
// train/val/test (written as holdout.txt beside the other split files).
struct Imported3D {
  std::vector<Clip3D> clips;
  Splits splits;
  std::vector<std::string> holdout;
  ImportSummary summary;
  std::string licence;  // licence.txt (layout.h) when not empty
};
struct Imported2D {
  std::vector<Clip2D> clips;
  Splits splits;
  ImportSummary summary;
  std::string licence;
};
// write_dataset3d / write_dataset2d (data/layout.h) plus holdout.txt and licence.txt, all in one
// StagingDir (data/stager.h): `dir` must not exist or be empty, and a failure leaves nothing.
void write_imported(const std::filesystem::path& dir, const Imported3D& data);
void write_imported(const std::filesystem::path& dir, const Imported2D& data);

// Runs fn(i) for i in [0, n) on the OpenMP threads (dynamic schedule: clip sizes vary a lot).
// Exceptions do not escape the threads: after the loop the error of the lowest failing index is
// rethrown (so the message does not depend on the thread count). With `progress` non-empty a line
// "<progress>: k/n" is rewritten on stderr about once a second.
void for_each_clip(int64_t n, const std::function<void(int64_t)>& fn, std::string_view progress = {});

// Splits a clip (F, 22, 3) at `fps` that is not shorter than `max_seconds` into ceil(F / max)
// equal consecutive segments of at most max = ceil(max_seconds · fps) − 1 frames (199 for 10 s at
// 20 fps: HumanML3D's loader keeps 40 <= F < 200; lengths differ by at most one frame), each
// placed again in HumanML3D's conventions (geometry/retarget.h to_humanml3d_convention) and named
// NAME_000, NAME_001, ...; a clip that fits is returned unchanged. max_seconds <= 0 keeps it whole.
// Every segment keeps the clip's captions (the labels describe the whole take).
std::vector<Clip3D> split_long_clip(Clip3D clip, double max_seconds);

// A text file of one name per line (a split list), written atomically.
void write_name_list(const std::filesystem::path& path, const std::vector<std::string>& names);

// 64-bit FNV-1a of a string (tensor/hash.h), mixed with a seed: the deterministic per-clip choices (captions,
// cameras) hash the clip's name, so they do not depend on the clip order or the thread count.
uint64_t name_hash(std::string_view name, uint64_t seed = 0);

// Splits to clip names after segmenting: a segment goes where its source clip went. `parent`
// maps segment name -> clip name.
Splits expand_splits(const Splits& by_clip,
                     const std::vector<std::pair<std::string, std::string>>& segment_parent);

}  // namespace m23::data
