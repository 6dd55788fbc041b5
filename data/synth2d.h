#pragma once
// m23-data synth2d: 2D "videos" made from 3D clips, keeping only the 2D (for experiments where the
// 3D truth is held back): per clip (and view) a hand-held perspective camera films the motion and a
// detector-like error model turns the exact projections into keypoints with confidences.
//
// Camera (all draws from Philox seeded by a hash of (seed, clip name, view): deterministic for a
// seed, independent of the clip order and the thread count):
//   - a 1920x1080 image with a 50 mm-equivalent lens (focal_px = focal_mm / 36 mm · width = 2667 px);
//   - the operator stands at the azimuth U(0, 2π) (views spread evenly from it) at a height U(1.2,
//     1.8) m, at the distance where the person's height fills U(40 %, 70 %) of the image height
//     (about 6–11 m for 1.7 m at 50 mm), and dollies slowly forward and back (smooth noise,
//     `dolly` m std over ~1 s), stepping back whenever the person comes nearer than min_distance
//     or than the distance where they would fill 90 % of the image height (~5 m at 50 mm);
//   - the camera pans (and tilts) to follow the root with a lag (an exponential follower with time
//     constant pan_lag), plus hand shake: smooth noise of `shake` px std over ~0.08 s moving the
//     look-at point across the image. No roll (geometry/camera.h has none).
// Detector errors (off with detector_errors = false: the exact projections, for checks):
//   - per joint and frame Gaussian noise of std noise · h(t) px, h(t) = the person's height in the
//     image at frame t (so "a few px" for a person of a few hundred px), times occluded_factor for
//     joints more than 0.1 m behind the pelvis as seen from the camera ("occluded-ish");
//   - temporal jitter: a per-frame shift of the whole skeleton, std jitter · h(t) (a detector box
//     that wobbles from frame to frame);
//   - confidence 0.98 · exp(−(|n|/σ)² / 8), times 0.75 when occluded-ish; joints dropped with
//     probability `drop` (twice that when occluded-ish) get confidence 0, as do joints outside the
//     image or behind the camera.
// Box normalisation, per clip and view (not per frame, so the camera's pan and the person's
// travel stay in the data, as in a real video): the square of side box_margin · (largest side of
// the bounding box of all confident joints over the clip), centred on that box, is mapped to
// box_size x box_size pixels (480: a Penn Action frame's width). The output is pixels of that crop,
// origin top-left, y down: the same kind of coordinates import-penn writes (Penn Action pixels).
//
// Joint sets: smpl22 (all 22), or coco17 from the SMPL joints COCO has: shoulders, elbows, wrists,
// hips, knees, ankles; both ears = the SMPL head joint (so that keypoints.h to_smpl22, which takes
// the head as the mean of the ears, gets it back), nose and eyes confidence 0 (SMPL has no face).
// The output is at `fps` (30, the video rate of Penn Action): the 3D clip is resampled first.
// Captions are copied; the 3D joints and cameras are not written.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "data/import_common.h"
#include "geometry/camera.h"
#include "geometry/keypoints.h"
#include "tensor/tensor.h"

namespace m23::data {

struct Synth2DOptions {
  int views = 1;
  double fps = 30;
  int image_width = 1920, image_height = 1080;
  double focal_mm = 50, sensor_width_mm = 36;
  double person_fraction_min = 0.4, person_fraction_max = 0.7;
  double camera_height_min = 1.2, camera_height_max = 1.8;  // metres above the floor
  double pan_lag = 0.5;                                     // seconds
  double dolly = 0.5;                                       // metres (std)
  double min_distance = 2.0;                                // metres, horizontal
  double shake = 3.0;                                       // pixels (std)
  double noise = 0.01, jitter = 0.004;                      // fractions of the person's image height (std)
  double occluded_factor = 1.5;
  double drop = 0.02;
  double box_size = 480, box_margin = 1.2;
  geometry::KeypointSet joint_set = geometry::KeypointSet::Smpl22;
  uint64_t seed = 0;
  bool detector_errors = true;
  bool progress = false;  // a progress line on stderr
};

// One filmed view of a clip, with what the checks need (only `clip` is written).
struct Synth2DView {
  Clip2D clip;                            // box-normalised keypoints in the joint set, at options.fps
  std::vector<geometry::Camera> cameras;  // per frame, perspective, image pixels (geometry/camera.h)
  Tensor joints;                          // (F, 22, 3) the 3D joints at options.fps, metres
  Tensor clean;                           // (F, 22, 2) exact projections, image pixels
  Tensor pixels;                          // (F, 22, 2) with the detector errors, image pixels
  Tensor confidence;                      // (F, 22)
  std::vector<uint8_t> dropped;           // (F · 22) 1 = dropped by the detector model
  int64_t out_of_frame = 0, behind = 0;
  double box_scale = 1, box_cx = 0, box_cy = 0;  // crop = (pixel − (cx, cy)) · scale + box_size / 2
};

// clip.joints (F, 22, 3) metres at clip.fps -> view `view` (0 <= view < options.views).
Synth2DView synth2d_view(const Clip3D& clip, int view, const Synth2DOptions& options);

// Every clip of a 3D layout (read_clips3d "all") x views. Splits follow the 3D dataset's
// train/val/test files (views of one clip stay together; names NAME, or NAME_v0.. with views > 1);
// clips of its holdout.txt go to train: held out of the 3D data, they are what the 2D data add.
Imported2D synth2d(const std::filesystem::path& in3d, const Synth2DOptions& options);

}  // namespace m23::data
