// m23-data import-bandai DIR -o OUT [--holdout-contents dance-short,kick] [--max-seconds 10] ...
//   the Bandai-Namco BVH dataset (clips.tsv + d1/ d2/) -> the HumanML3D 3D layout, captions from
//   content and style, splits by clip (data/import_bandai.h).
// m23-data import-amc TREE -o OUT [--labels FILE] [--skip-unlabelled] [--source-fps 120] ...
//   a tree of ASF/AMC files (HDM05, CMU) -> the 3D layout (data/import_amc.h).
// m23-data import-penn DIR -o OUT [--sides auto|stored|swap] [--val-fraction 0.1] ...
//   Penn Action's 13-joint keypoints -> the 2D layout with the subject's sides
//   (data/import_penn.h).
// Each ends with a one-line summary (clips, frames, hours, skipped with reasons, seconds). OUT must
// not exist or be empty; a failed import leaves nothing behind.
#include <fmt/format.h>

#include <chrono>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "data/import_amc.h"
#include "data/import_bandai.h"
#include "data/import_penn.h"
#include "tensor/error.h"

namespace {

using namespace m23;
using namespace m23::data;

// The importers say which of their options a bad value came from (OptionError); the command says
// which flag set it.
struct Flag {
  const char* option;  // the options struct's field
  const char* flag;
  const char* hint = "";
};

template <class Import>
auto naming_flags(Import&& import, std::initializer_list<Flag> flags) {
  try {
    return import();
  } catch (const OptionError& e) {
    for (const Flag& f : flags)
      if (e.option() == f.option)
        throw Error(fmt::format("{}: {}: {}{}", e.op(), f.flag, e.problem(), f.hint));
    throw;
  }
}

struct BandaiArgs {
  std::string in, out;
  std::vector<std::string> holdout;
  BandaiImportOptions opt;
  bool quiet = false;
};

void run_bandai(BandaiArgs& a) {
  const auto start = std::chrono::steady_clock::now();
  a.opt.holdout_contents = a.holdout;
  a.opt.progress = !a.quiet;
  Imported3D d =
      naming_flags([&] { return import_bandai(a.in, a.opt); }, {{"holdout_contents", "--holdout-contents"}});
  const double t_import = d.summary.wall_seconds;
  write_imported(a.out, d);
  d.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  fmt::print("{} (import {:.1f} s) -> {} (train {}, val {}, test {}, holdout {})\n",
             d.summary.line("import-bandai"), t_import, a.out, d.splits.train.size(), d.splits.val.size(),
             d.splits.test.size(), d.holdout.size());
}

struct AmcArgs {
  std::string in, out, labels;
  AmcImportOptions opt;
  bool quiet = false;
};

void run_amc(AmcArgs& a) {
  const auto start = std::chrono::steady_clock::now();
  a.opt.labels = a.labels;
  a.opt.progress = !a.quiet;
  Imported3D d = naming_flags([&] { return import_amc(a.in, a.opt); },
                              {{"labels", "--labels", " (--labels FILE, or --skip-unlabelled)"}});
  const double t_import = d.summary.wall_seconds;
  write_imported(a.out, d);
  d.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  fmt::print("{} (import {:.1f} s) -> {} (train {}, val {}, test {})\n", d.summary.line("import-amc"),
             t_import, a.out, d.splits.train.size(), d.splits.val.size(), d.splits.test.size());
}

struct PennArgs {
  std::string in, out;
  PennImportOptions opt;
  bool quiet = false;
};

void run_penn(PennArgs& a) {
  const auto start = std::chrono::steady_clock::now();
  a.opt.progress = !a.quiet;
  PennSideReport sides;
  Imported2D d = naming_flags([&] { return import_penn(a.in, a.opt, &sides); }, {{"sides", "--sides"}});
  const double t_import = d.summary.wall_seconds;
  if (!a.quiet)
    fmt::print("left/right (pose_view, frames with both shoulders and hips visible):\n{}", sides.describe());
  const bool swapped = a.opt.sides == "swap" || (a.opt.sides == "auto" && sides.verdict() < 0);
  write_imported(a.out, d);
  d.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  fmt::print("{} (import {:.1f} s) -> {} (train {}, val {}, test {}; sides: {})\n",
             d.summary.line("import-penn"), t_import, a.out, d.splits.train.size(), d.splits.val.size(),
             d.splits.test.size(), swapped ? "stored left/right swapped to the subject's" : "as stored");
}

void split_options(CLI::App& sub, double& val, double& test, uint64_t& seed) {
  sub.add_option("--val-fraction", val, "fraction of clips in val (by a hash of the clip name)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  sub.add_option("--test-fraction", test, "fraction of clips in test")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  sub.add_option("--seed", seed, "seed of the split hash")->capture_default_str();
}

const data_cli::Registrar kImportBandai(
    "import-bandai",
    "Bandai-Namco BVH dataset (clips.tsv, d1/, d2/) -> HumanML3D 3D layout with captions from content and "
    "style",
    [](CLI::App& sub) {
      auto a = std::make_shared<BandaiArgs>();
      sub.footer(
          "Every clip: BVH -> SMPL-22 joints (metres, y up, floor 0, frame 0 at the origin facing +z), 30 -> "
          "20 fps,\n"
          "3-4 captions from its content and style labels (\"a person walks forward happily.\", \"someone "
          "walks along\n"
          "in a cheerful mood.\"; dataset-2's style 'normal' adds no style words). Clips of --max-seconds or "
          "more "
          "are split\n"
          "into equal segments NAME_000, NAME_001, ... (HumanML3D keeps clips under 10 s). Splits are by "
          "take.");
      sub.add_option("IN", a->in, "the Bandai folder (with clips.tsv)")->required();
      sub.add_option("-o,--output", a->out, "dataset directory to create (must not exist or be empty)")
          ->required();
      sub.add_option("--holdout-contents", a->holdout,
                     "contents kept out of train/val/test, listed in holdout.txt (e.g. dance-short,kick)")
          ->delimiter(',');
      sub.add_option("--max-seconds", a->opt.max_seconds,
                     "split longer clips into segments; 0 keeps clips whole")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      split_options(sub, a->opt.val_fraction, a->opt.test_fraction, a->opt.seed);
      sub.add_option(
             "--licence", a->opt.licence,
             "the data's licence, one line, written to licence.txt and recorded by m23-train in every "
             "model trained on it (\"\" writes none)")
          ->capture_default_str();
      sub.add_flag("-q,--quiet", a->quiet, "no progress line");
      sub.callback([a] { run_bandai(*a); });
    });

const data_cli::Registrar kImportAmc(
    "import-amc",
    "tree of ASF/AMC files (HDM05, CMU) -> HumanML3D 3D layout, captions from labels or HDM05 classes",
    [](CLI::App& sub) {
      auto a = std::make_shared<AmcArgs>();
      sub.footer(
          "Each .amc is paired with the .asf of its directory (or a parent) whose name prefixes it "
          "(HDM_bd.asf for\n"
          "HDM_bd_*.amc, 01.asf for 01_*.amc), or the only one there. Captions: --labels TSV lines\n"
          "'KEY<TAB>caption[<TAB>caption...]' with KEY = the AMC path relative to TREE (with or without "
          ".amc), the\n"
          "file stem, or an HDM05 class (squat1Reps); else HDM05 classes from a built-in table "
          "(kickLFront1Reps ->\n"
          "\"a person kicks forward with the left leg.\"); anything else is an error naming the files, "
          "unless\n"
          "--skip-unlabelled. Motion: metres, SMPL-22, HumanML3D placement, --source-fps -> 20 fps.");
      sub.add_option("IN", a->in, "directory tree with .asf and .amc files")->required();
      sub.add_option("-o,--output", a->out, "dataset directory to create (must not exist or be empty)")
          ->required();
      sub.add_option("--labels", a->labels, "TSV of captions by AMC path or class");
      sub.add_flag("--skip-unlabelled", a->opt.skip_unlabelled, "skip (and count) files without captions");
      sub.add_option("--source-fps", a->opt.source_fps, "frame rate of the AMC files (not stored in them)")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_option("--max-seconds", a->opt.max_seconds,
                     "split longer clips into segments; 0 keeps clips whole")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      split_options(sub, a->opt.val_fraction, a->opt.test_fraction, a->opt.seed);
      sub.add_option(
             "--licence", a->opt.licence,
             "the data's licence, one line, written to licence.txt and recorded by m23-train in every "
             "model trained on it (\"\" writes none)")
          ->capture_default_str();
      sub.add_flag("-q,--quiet", a->quiet, "no progress line");
      sub.callback([a] { run_amc(*a); });
    });

const data_cli::Registrar kImportPenn(
    "import-penn",
    "Penn Action 13-joint 2D keypoints -> 2D layout (penn13, subject's sides, captions from actions)",
    [](CLI::App& sub) {
      auto a = std::make_shared<PennArgs>();
      sub.footer(
          "Keypoints stay in pixels (origin top-left, y down), 30 fps; confidence = visibility (1 -> 1, 0 -> "
          "0).\n"
          "Left/right: the stored left_* joints are the subject's right (in 'front' views the stored left "
          "shoulder\n"
          "is at smaller image x, in 'back' views at larger x); --sides auto decides from that count on the "
          "data\n"
          "and swaps. Splits: the dataset's train flag, val carved from train by a hash. Clips with points "
          "outside\n"
          "the stated image (4 jump_rope clips) are kept unchanged and counted.");
      sub.add_option("IN", a->in, "the penn_action folder (clips.tsv, keypoints.npy, visibility.npy)")
          ->required();
      sub.add_option("-o,--output", a->out, "dataset directory to create (must not exist or be empty)")
          ->required();
      sub.add_option("--sides", a->opt.sides, "auto (from the data), stored, swap")->capture_default_str();
      sub.add_option("--val-fraction", a->opt.val_fraction, "fraction of the train clips moved to val")
          ->capture_default_str()
          ->check(CLI::Range(0.0, 1.0));
      sub.add_option("--seed", a->opt.seed, "seed of the val hash")->capture_default_str();
      sub.add_option("--min-frames", a->opt.min_frames, "skip (and count) shorter clips; 0 keeps all")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--repeat-reps", a->opt.repeat_seconds,
                     "play each one-repetition clip of a repetition exercise (bench press, jumping jacks, "
                     "pull-up, push-up, sit-up, squat) back to back until it lasts this many seconds "
                     "(0: as recorded)")
          ->capture_default_str()
          ->check(CLI::Range(0.0, 3600.0));
      sub.add_option("--repeat-max-return", a->opt.repeat_max_return,
                     "--repeat-reps: a clip counts as one repetition if its last pose is within this "
                     "share of its farthest pose from the first")
          ->capture_default_str()
          ->check(CLI::Range(0.0, 1.0));
      sub.add_flag("--all-train", a->opt.all_train,
                   "every clip in the train split (the dataset's test videos too: for a model whose "
                   "measures do not use them)");
      sub.add_option(
             "--licence", a->opt.licence,
             "the data's licence, one line, written to licence.txt and recorded by m23-train in every "
             "model trained on it (\"\" writes none)")
          ->capture_default_str();
      sub.add_flag("-q,--quiet", a->quiet, "no progress line, no side report");
      sub.callback([a] { run_penn(*a); });
    });

}  // namespace
