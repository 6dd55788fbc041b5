// m23-data procedural -o DIR [--clips N] [--seed S] [--families walk,jump] [--list-families]
//   The built-in synthetic dataset (data/procedural.h): N clips of 16 procedural motion
//   families with captions, written in the HumanML3D layout (data/layout.h) with
//   train/val/test splits. Deterministic for a seed; the directory must not exist or be empty, and
//   nothing is left behind on failure.
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "data/layout.h"
#include "data/procedural.h"
#include "tensor/error.h"

namespace {

using namespace m23;

struct ProceduralArgs {
  std::string out;
  data::ProceduralOptions opt;
  std::vector<std::string> families;
  double val = 0.1, test = 0.1;
  bool list = false, quiet = false;
};

void progress(int done, int total) {
  static int last = -1;
  if (total < 1000) return;
  const int pct = static_cast<int>(100LL * done / total);
  if (pct / 10 == last / 10 && done != total) return;
  last = pct;
  fmt::print(stderr, "procedural: {}/{} clips ({}%)\n", done, total, pct);
}

void run_procedural(ProceduralArgs a) {
  if (a.list) {
    for (data::Family f : data::all_families())
      fmt::print("{:<14} {}\n", data::family_name(f), data::family_description(f));
    return;
  }
  M23_CHECK(!a.out.empty(), "procedural: -o DIR is required (or --list-families)");
  for (const std::string& name : a.families) a.opt.families.push_back(data::family_from_name(name));
  M23_CHECK(a.val >= 0 && a.test >= 0 && a.val + a.test < 1,
            "procedural: --val {} and --test {} must be >= 0 with a sum below 1", a.val, a.test);
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<data::Clip3D> clips = data::generate_procedural(a.opt, a.quiet ? nullptr : progress);
  const double gen_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::vector<std::string> names;
  int64_t frames = 0;
  for (const auto& c : clips) {
    names.push_back(c.name);
    frames += c.joints.frames;
  }
  const data::Splits splits = data::make_splits(names, a.val, a.test, a.opt.seed);
  data::write_dataset3d(a.out, clips, splits);
  const double all_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  fmt::print(
      "procedural: {} clips ({} train, {} val, {} test), {:.2f} h at {} fps, seed {} -> {} "
      "(generated in {:.2f} s, written in {:.2f} s)\n",
      clips.size(), splits.train.size(), splits.val.size(), splits.test.size(),
      static_cast<double>(frames) / a.opt.fps / 3600.0, a.opt.fps, a.opt.seed, a.out, gen_s, all_s - gen_s);
}

const data_cli::Registrar kProcedural(
    "procedural", "the built-in synthetic dataset: N procedural clips of 16 motion families with captions",
    [](CLI::App& sub) {
      auto a = std::make_shared<ProceduralArgs>();
      sub.footer(
          "What the data is: synthetic motion made by hand-designed kinematic models on the SMPL-22\n"
          "skeleton (HumanML3D's bone lengths, scaled 0.94-1.06 per clip), NOT motion capture. Walks,\n"
          "jogs and runs (forward, backward, sideways, circles, then stop/turn) use footstep planning\n"
          "with planted feet and leg IK; jumps, hops and jumping jacks have ballistic flights; the other\n"
          "families (turn_around, stand, squat, crouch, kick, punch, wave, raise_arms, bow, clap) keep\n"
          "the feet planted. Bone lengths are constant, the floor is y = 0 and planted feet do not\n"
          "slide. Each clip has 3-5 captions naming the action and its side/direction (the subject's\n"
          "own left/right). It lets everything run without a dataset; a model trained on it learns the\n"
          "families' gross semantics, not real human style. Layout: HumanML3D's (new_joints at 20 fps,\n"
          "new_joint_vecs, texts, train/val/test/all.txt, Mean/Std); clip names P<index>_<family>.\n"
          "Deterministic for --seed: clip i is the same whatever --clips is.");
      sub.add_option("-o,--output", a->out, "output directory (must not exist or be empty)");
      sub.add_option("--clips", a->opt.clips, "number of clips (families in turn)")
          ->capture_default_str()
          ->check(CLI::Range(1, 10000000));
      sub.add_option("--seed", a->opt.seed, "random seed")->capture_default_str();
      sub.add_option("--families", a->families, "only these families, comma separated (see --list-families)")
          ->delimiter(',');
      sub.add_option("--min-seconds", a->opt.min_seconds, "shortest clip")
          ->capture_default_str()
          ->check(CLI::Range(1.0, 60.0));
      sub.add_option("--max-seconds", a->opt.max_seconds, "longest clip")
          ->capture_default_str()
          ->check(CLI::Range(1.0, 60.0));
      sub.add_option("--fps", a->opt.fps, "generation frame rate (the layout stores 20 fps)")
          ->capture_default_str()
          ->check(CLI::Range(10.0, 240.0));
      sub.add_option("--val", a->val, "fraction of clips in val.txt")
          ->capture_default_str()
          ->check(CLI::Range(0.0, 0.9));
      sub.add_option("--test", a->test, "fraction of clips in test.txt")
          ->capture_default_str()
          ->check(CLI::Range(0.0, 0.9));
      sub.add_option("--threads", a->opt.threads, "threads (0 = OpenMP's default)")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_flag("--list-families", a->list, "print the families and what varies in each, then exit");
      sub.add_flag("--quiet", a->quiet, "no progress lines");
      sub.callback([a] { run_procedural(*a); });
    });

}  // namespace
