#include "data/synth2d.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>

#include "geometry/resample.h"
#include "tensor/error.h"
#include "tensor/rng.h"

namespace m23::data {
using geometry::Camera;
using geometry::Intrinsics;
using geometry::KeypointClip;
using geometry::KeypointSet;
using geometry::Positions;
using geometry::positions_from_tensor;
using geometry::resample_rate;
using geometry::to_tensor;

namespace fs = std::filesystem;

namespace {

using Eigen::Vector3d;

// n standard normals / uniforms from the generator's stream.
std::vector<double> normals(Generator& g, int64_t n) {
  std::vector<float> v(static_cast<size_t>(std::max<int64_t>(n, 1)));
  fill_normal(v.data(), static_cast<int64_t>(v.size()), g.seed(), g.reserve(v.size()));
  return {v.begin(), v.begin() + n};
}
std::vector<double> uniforms(Generator& g, int64_t n) {
  std::vector<float> v(static_cast<size_t>(std::max<int64_t>(n, 1)));
  fill_uniform(v.data(), static_cast<int64_t>(v.size()), g.seed(), g.reserve(v.size()));
  return {v.begin(), v.begin() + n};
}

// Smooth noise over F frames: white noise low-passed by a Gaussian of `sigma` frames, scaled to
// unit standard deviation over the clip (so the asked amplitude holds for short clips too).
std::vector<double> smooth_noise(Generator& g, int64_t F, double sigma) {
  const int64_t r = static_cast<int64_t>(std::ceil(3 * sigma));
  const std::vector<double> w = normals(g, F + 2 * r);
  std::vector<double> k(static_cast<size_t>(2 * r + 1));
  for (int64_t i = -r; i <= r; ++i)
    k[static_cast<size_t>(i + r)] = std::exp(-0.5 * i * i / std::max(sigma * sigma, 1e-12));
  std::vector<double> out(static_cast<size_t>(F), 0.0);
  double mean = 0;
  for (int64_t t = 0; t < F; ++t) {
    double s = 0;
    for (int64_t i = 0; i <= 2 * r; ++i) s += k[static_cast<size_t>(i)] * w[static_cast<size_t>(t + i)];
    out[static_cast<size_t>(t)] = s;
    mean += s;
  }
  mean /= std::max<int64_t>(F, 1);
  double var = 0;
  for (double& v : out) var += (v - mean) * (v - mean);
  const double sd = std::sqrt(var / std::max<int64_t>(F, 1));
  for (double& v : out) v = sd > 1e-12 ? (v - mean) / sd : 0.0;
  return out;
}

// The camera at `position` looking at `target` (geometry/camera.h parametrisation, no roll).
Camera look_at(const Vector3d& position, const Vector3d& target, const Intrinsics& in) {
  const Vector3d off = position - target;
  const double d = off.norm();
  M23_CHECK(d > 1e-6, "synth2d: the camera is at its target");
  const double e = std::asin(std::clamp(off.y() / d, -1.0, 1.0));
  const double h = std::atan2(-off.x(), -off.z());
  return Camera(h, e, d, target, in);
}

// SMPL-22 index of each COCO-17 joint; -1 = absent (confidence 0, position of the head).
constexpr int kCocoFromSmpl[17] = {-1, -1, -1, 15, 15, 16, 17, 18, 19, 20, 21, 1, 2, 4, 5, 7, 8};

}  // namespace

Synth2DView synth2d_view(const Clip3D& clip, int view, const Synth2DOptions& o) {
  M23_CHECK(o.views >= 1 && view >= 0 && view < o.views, "synth2d: view {} of {}", view, o.views);
  M23_CHECK(clip.joints.frames >= 1 && clip.joints.joints == 22,
            "synth2d: {}: expected joints (F, 22, 3), got ({}, {}, 3)", clip.name, clip.joints.frames,
            clip.joints.joints);
  M23_CHECK(o.fps > 0 && clip.fps > 0 && o.image_width > 0 && o.image_height > 0 && o.focal_mm > 0 &&
                o.sensor_width_mm > 0 && o.box_size > 0 && o.box_margin >= 1 && o.pan_lag >= 0,
            "synth2d: invalid options (fps, image size, focal, box must be positive, box margin >= 1)");
  Synth2DView out;
  Tensor joints = to_tensor(clip.joints);
  if (std::abs(clip.fps - o.fps) > 1e-9 * o.fps) joints = resample_rate(joints, clip.fps, o.fps);
  const Positions P = positions_from_tensor(joints, clip.name);
  const int64_t F = P.frames;
  out.joints = joints;

  Generator g(name_hash(fmt::format("{}#{}", clip.name, view), o.seed));
  const std::vector<double> u = uniforms(g, 2);
  const double focal = o.focal_mm / o.sensor_width_mm * o.image_width;
  const Intrinsics in{focal, 0.5 * o.image_width, 0.5 * o.image_height};
  double height = 0;
  for (int64_t t = 0; t < F; ++t) {
    double lo = 1e30, hi = -1e30;
    for (int j = 0; j < 22; ++j) {
      lo = std::min(lo, P(t, j).y());
      hi = std::max(hi, P(t, j).y());
    }
    height = std::max(height, hi - lo);
  }
  height = std::max(height, 0.5) + 0.1;  // the head joint is ~0.1 m below the top of the head
  const double frac = o.person_fraction_min + (o.person_fraction_max - o.person_fraction_min) * u[0];
  const double d0 = focal * height / (frac * o.image_height);
  const double cam_h = o.camera_height_min + (o.camera_height_max - o.camera_height_min) * u[1];
  // One base azimuth per clip (not per view), so that the views spread evenly around it.
  const double az0 = uniform_at(name_hash(clip.name, o.seed), 0);
  const double az = 2 * std::numbers::pi * (az0 + static_cast<double>(view) / o.views);
  const Vector3d r0 = P(0, 0);
  const double dh = std::sqrt(std::max(d0 * d0 - (cam_h - r0.y()) * (cam_h - r0.y()), 0.25 * d0 * d0));
  const Vector3d toward(std::sin(az), 0, std::cos(az));  // horizontal, from the operator to the person
  const Vector3d p0(r0.x() - toward.x() * dh, cam_h, r0.z() - toward.z() * dh);
  const std::vector<double> dolly = smooth_noise(g, F, 1.0 * o.fps);
  const std::vector<double> sx = smooth_noise(g, F, 0.08 * o.fps), sy = smooth_noise(g, F, 0.08 * o.fps);
  const double alpha = o.pan_lag > 0 ? 1 - std::exp(-1.0 / (o.fps * o.pan_lag)) : 1.0;

  // Nearer than where the person fills 90 % of the image height, the operator steps back.
  const double min_distance = std::max(o.min_distance, focal * height / (0.9 * o.image_height));
  Vector3d look = r0, push = Vector3d::Zero();
  out.cameras.reserve(static_cast<size_t>(F));
  for (int64_t t = 0; t < F; ++t) {
    const Vector3d r = P(t, 0);
    if (t > 0) look += alpha * (r - look);
    Vector3d pos = p0 + push + toward * (o.dolly * dolly[static_cast<size_t>(t)]);
    Vector3d flat = pos - r;
    flat.y() = 0;
    if (flat.norm() < min_distance) {  // the operator steps back along the line to the person
      const Vector3d dir = flat.norm() > 1e-6 ? Vector3d(flat / flat.norm()) : Vector3d(-toward);
      const Vector3d step = dir * (min_distance - flat.norm());
      push += step;
      pos += step;
    }
    const Camera base = look_at(pos, look, in);
    const double px = base.distance() / focal * o.shake;  // metres at the target per pixel of shake
    const Vector3d shaken = look + base.rotation_c2w().col(0) * (px * sx[static_cast<size_t>(t)]) +
                            base.rotation_c2w().col(1) * (px * sy[static_cast<size_t>(t)]);
    out.cameras.push_back(look_at(pos, shaken, in));
  }

  // Exact projections and depths.
  out.clean = Tensor::empty({F, 22, 2});
  float* cl = out.clean.data();
  std::vector<double> depth(static_cast<size_t>(F * 22));
  std::vector<uint8_t> behind(static_cast<size_t>(F * 22), 0);
  for (int64_t t = 0; t < F; ++t)
    for (int j = 0; j < 22; ++j) {
      const Camera& c = out.cameras[static_cast<size_t>(t)];
      const Vector3d x = c.to_camera(P(t, j));
      const size_t k = static_cast<size_t>(t * 22 + j);
      depth[k] = x.z();
      if (x.z() <= 0.05) {
        behind[k] = 1;
        ++out.behind;
        cl[k * 2] = static_cast<float>(in.cx);
        cl[k * 2 + 1] = static_cast<float>(in.cy);
        continue;
      }
      cl[k * 2] = static_cast<float>(in.focal * x.x() / x.z() + in.cx);
      cl[k * 2 + 1] = static_cast<float>(in.focal * x.y() / x.z() + in.cy);
    }

  // Detector errors.
  out.pixels = out.clean.clone();
  out.confidence = Tensor::ones({F, 22});
  out.dropped.assign(static_cast<size_t>(F * 22), 0);
  float* px = out.pixels.data();
  float* conf = out.confidence.data();
  if (o.detector_errors) {
    const std::vector<double> n = normals(g, F * 22 * 2), jit = normals(g, F * 2), ud = uniforms(g, F * 22);
    for (int64_t t = 0; t < F; ++t) {
      double lo = 1e30, hi = -1e30;
      for (int j = 0; j < 22; ++j)
        if (!behind[static_cast<size_t>(t * 22 + j)]) {
          lo = std::min<double>(lo, cl[(t * 22 + j) * 2 + 1]);
          hi = std::max<double>(hi, cl[(t * 22 + j) * 2 + 1]);
        }
      const double h = hi > lo ? hi - lo : 0.0;
      const double s0 = o.noise * h, sj = o.jitter * h;
      const double jx = sj * jit[static_cast<size_t>(t * 2)], jy = sj * jit[static_cast<size_t>(t * 2 + 1)];
      const double pelvis = depth[static_cast<size_t>(t * 22)];
      for (int j = 0; j < 22; ++j) {
        const size_t k = static_cast<size_t>(t * 22 + j);
        const bool occ = depth[k] > pelvis + 0.1;
        const double s = s0 * (occ ? o.occluded_factor : 1.0);
        const double nx = s * n[k * 2], ny = s * n[k * 2 + 1];
        px[k * 2] = static_cast<float>(cl[k * 2] + nx + jx);
        px[k * 2 + 1] = static_cast<float>(cl[k * 2 + 1] + ny + jy);
        const double e2 = s > 0 ? (nx * nx + ny * ny) / (s * s) : 0.0;
        conf[k] = static_cast<float>(0.98 * std::exp(-e2 / 8) * (occ ? 0.75 : 1.0));
        if (ud[k] < o.drop * (occ ? 2.0 : 1.0)) {
          out.dropped[k] = 1;
          conf[k] = 0;
        }
      }
    }
  }
  for (int64_t k = 0; k < F * 22; ++k) {
    if (behind[static_cast<size_t>(k)]) {
      conf[k] = 0;
      continue;
    }
    if (px[k * 2] < 0 || px[k * 2 + 1] < 0 || px[k * 2] >= o.image_width || px[k * 2 + 1] >= o.image_height) {
      conf[k] = 0;
      ++out.out_of_frame;
    }
  }

  // Box normalisation over the confident joints of the whole clip (all joints if none is).
  double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
  for (int pass = 0; pass < 2 && x0 > x1; ++pass)
    for (int64_t k = 0; k < F * 22; ++k)
      if ((pass == 1 && !behind[static_cast<size_t>(k)]) || conf[k] > 0) {
        x0 = std::min<double>(x0, px[k * 2]);
        x1 = std::max<double>(x1, px[k * 2]);
        y0 = std::min<double>(y0, px[k * 2 + 1]);
        y1 = std::max<double>(y1, px[k * 2 + 1]);
      }
  if (x0 > x1) x0 = x1 = in.cx, y0 = y1 = in.cy;
  const double side = o.box_margin * std::max({x1 - x0, y1 - y0, 1.0});
  out.box_scale = o.box_size / side;
  out.box_cx = 0.5 * (x0 + x1);
  out.box_cy = 0.5 * (y0 + y1);

  const bool coco = o.joint_set == KeypointSet::Coco17;
  const int J = coco ? 17 : 22;
  KeypointClip& kc = out.clip.keypoints;
  kc.set = coco ? KeypointSet::Coco17 : KeypointSet::Smpl22;
  kc.fps = o.fps;
  kc.xy = Tensor::empty({F, J, 2});
  kc.confidence = Tensor::empty({F, J});
  float* oxy = kc.xy.data();
  float* oc = kc.confidence.data();
  for (int64_t t = 0; t < F; ++t)
    for (int j = 0; j < J; ++j) {
      const int s = coco ? kCocoFromSmpl[j] : j;
      const size_t k = static_cast<size_t>(t * 22 + (s < 0 ? 15 : s));
      oxy[(t * J + j) * 2] = static_cast<float>((px[k * 2] - out.box_cx) * out.box_scale + 0.5 * o.box_size);
      oxy[(t * J + j) * 2 + 1] =
          static_cast<float>((px[k * 2 + 1] - out.box_cy) * out.box_scale + 0.5 * o.box_size);
      oc[t * J + j] = s < 0 ? 0.0f : conf[k];
    }
  out.clip.name = o.views > 1 ? fmt::format("{}_v{}", clip.name, view) : clip.name;
  out.clip.captions = clip.captions;
  return out;
}

Imported2D synth2d(const fs::path& in3d, const Synth2DOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<Clip3D> clips = read_clips3d(in3d, "all");
  M23_CHECK(!clips.empty(), "synth2d: {}: no clips", in3d.string());
  const int64_t n = static_cast<int64_t>(clips.size()) * o.views;
  std::vector<Synth2DView> views(static_cast<size_t>(n));
  std::vector<Clip2D> out_clips(static_cast<size_t>(n));
  std::vector<int64_t> dropped(static_cast<size_t>(n)), outside(static_cast<size_t>(n)),
      behind(static_cast<size_t>(n)), total(static_cast<size_t>(n));
  for_each_clip(
      n,
      [&](int64_t i) {
        Synth2DView v =
            synth2d_view(clips[static_cast<size_t>(i / o.views)], static_cast<int>(i % o.views), o);
        const size_t k = static_cast<size_t>(i);
        dropped[k] = std::count(v.dropped.begin(), v.dropped.end(), uint8_t{1});
        outside[k] = v.out_of_frame;
        behind[k] = v.behind;
        total[k] = static_cast<int64_t>(v.dropped.size());
        out_clips[k] = std::move(v.clip);
      },
      o.progress ? "synth2d" : "");
  Imported2D out;
  // Split membership of the 3D clips.
  std::map<std::string, int> where;
  const char* files[] = {"train", "val", "test", "holdout"};
  for (int s = 0; s < 4; ++s) {
    std::ifstream f(in3d / (std::string(files[s]) + ".txt"));
    std::string line;
    while (std::getline(f, line)) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (!line.empty()) where.emplace(line, s == 3 ? 0 : s);
    }
  }
  int64_t unsplit = 0, d = 0, oo = 0, b = 0, all = 0;
  for (int64_t i = 0; i < n; ++i) {
    const size_t k = static_cast<size_t>(i);
    const auto it = where.find(clips[k / static_cast<size_t>(o.views)].name);
    if (it == where.end()) {
      ++unsplit;
    } else {
      (it->second == 0   ? out.splits.train
       : it->second == 1 ? out.splits.val
                         : out.splits.test)
          .push_back(out_clips[k].name);
    }
    out.summary.frames += out_clips[k].keypoints.xy.size(0);
    out.summary.motion_seconds += static_cast<double>(out_clips[k].keypoints.xy.size(0)) / o.fps;
    d += dropped[k];
    oo += outside[k];
    b += behind[k];
    all += total[k];
  }
  out.clips = std::move(out_clips);
  out.summary.clips = n;
  if (unsplit) out.summary.remarks["in no split file of the 3D dataset (in all.txt only)"] = unsplit;
  out.summary.remarks[fmt::format("joints dropped by the detector model ({:.1f} %)",
                                  100.0 * d / std::max<int64_t>(all, 1))] = d;
  out.summary.remarks[fmt::format("joints out of frame ({:.2f} %)", 100.0 * oo / std::max<int64_t>(all, 1))] =
      oo;
  if (b) out.summary.remarks["joints behind the camera"] = b;
  out.licence = read_licence(in3d);  // rendered from the 3D data: its licence
  out.summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace m23::data
