// m23-data synth2d IN3D -o OUT2D [--views 1] [--seed 0] [--joint-set smpl22|coco17] [--no-errors] ...
//   "videos" of a 3D layout's clips: a hand-held perspective camera (pan with lag, dolly, shake,
//   50 mm on 1920x1080) and a detector-like error model (noise, jitter, dropped joints,
//   confidences), box-normalised to a 480-px person crop; only the 2D is written
//   (data/synth2d.h).
#include <fmt/format.h>

#include <chrono>
#include <memory>
#include <string>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "data/synth2d.h"

namespace {

using namespace m23;
using namespace m23::data;

struct Synth2DArgs {
  std::string in, out, joint_set = "smpl22";
  bool no_errors = false, quiet = false;
  Synth2DOptions opt;
};

void run_synth2d(Synth2DArgs& a) {
  const auto start = std::chrono::steady_clock::now();
  a.opt.joint_set = geometry::keypoint_set(a.joint_set);
  M23_CHECK(a.opt.joint_set != geometry::KeypointSet::Penn13,
            "synth2d: --joint-set must be smpl22 or coco17");
  a.opt.detector_errors = !a.no_errors;
  a.opt.progress = !a.quiet;
  Imported2D d = synth2d(a.in, a.opt);
  const double t_make = d.summary.wall_seconds;
  write_imported(a.out, d);
  d.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  fmt::print("{} (synthesis {:.1f} s) -> {} (train {}, val {}, test {})\n", d.summary.line("synth2d"), t_make,
             a.out, d.splits.train.size(), d.splits.val.size(), d.splits.test.size());
}

const data_cli::Registrar kSynth2D(
    "synth2d",
    "3D layout -> 2D layout of simulated hand-held videos (camera motion, detector errors; no 3D written)",
    [](CLI::App& sub) {
      auto a = std::make_shared<Synth2DArgs>();
      Synth2DOptions& o = a->opt;
      sub.footer(
          "Per clip and view: the operator stands at a random azimuth and height, at the distance where the "
          "person\n"
          "fills 40-70 % of the image height, dollies slowly, pans to follow the root with a lag and shakes "
          "a few px.\n"
          "Detector model: Gaussian noise (--noise x the person's image height), per-frame jitter of the "
          "whole\n"
          "skeleton, more noise and less confidence for joints behind the body, dropped joints (confidence "
          "0), joints\n"
          "outside the image confidence 0. Then each clip's person box (over the whole clip) is mapped to a\n"
          "--box-size square: pixels, origin top-left, y down, like Penn Action's. Output at --fps (30). "
          "Splits follow\n"
          "the 3D dataset (holdout.txt clips go to train). Deterministic for --seed.");
      sub.add_option("IN", a->in, "3D dataset directory (HumanML3D layout)")->required();
      sub.add_option("-o,--output", a->out, "2D dataset directory to create (must not exist or be empty)")
          ->required();
      sub.add_option("--views", o.views, "videos per clip (azimuths spread evenly)")
          ->capture_default_str()
          ->check(CLI::Range(1, 64));
      sub.add_option("--seed", o.seed, "seed of every random draw")->capture_default_str();
      sub.add_option("--joint-set", a->joint_set, "smpl22 or coco17")->capture_default_str();
      sub.add_option("--fps", o.fps, "frame rate of the videos")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_option("--image-width", o.image_width, "pixels")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_option("--image-height", o.image_height, "pixels")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_option("--focal-mm", o.focal_mm, "35 mm-equivalent focal length (36 mm sensor width)")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_option("--pan-lag", o.pan_lag, "seconds, time constant of the pan following the root")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--dolly", o.dolly, "metres, std of the slow dolly in/out")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--shake", o.shake, "pixels, std of the hand shake")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--noise", o.noise, "per-joint noise std, fraction of the person's image height")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--jitter", o.jitter, "per-frame whole-skeleton jitter std, same unit")
          ->capture_default_str()
          ->check(m23::apps::kNonNegative);
      sub.add_option("--drop", o.drop, "probability that a joint is dropped")
          ->capture_default_str()
          ->check(CLI::Range(0.0, 1.0));
      sub.add_option("--box-size", o.box_size, "side of the output crop, pixels")
          ->capture_default_str()
          ->check(m23::apps::kPositive);
      sub.add_flag("--no-errors", a->no_errors,
                   "exact projections: no noise, jitter or drops (camera motion kept)");
      sub.add_flag("-q,--quiet", a->quiet, "no progress line");
      sub.callback([a] { run_synth2d(*a); });
    });

}  // namespace
