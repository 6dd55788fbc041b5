#include "pipeline/views.h"

#include <fmt/format.h>

#include <cmath>

#include "geometry/local_motion.h"
#include "geometry/projection.h"
#include "tensor/error.h"
#include "tensor/io_npy.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::pipeline {
namespace {

using geometry::Camera;
constexpr int64_t kP = geometry::kLocalPoints;  // 22

// Writes lm (V, L, 22, 2) into x (B, V, 44, F) at sample b (channel 2p + a, frame f).
void put_views(Tensor& x, int64_t b, const Tensor& lm) {
  const int64_t V = x.size(1), F = x.size(3), L = lm.size(1);
  const Tensor c = lm.contiguous();
  const float* s = c.data();
  float* d = x.data();
  for (int64_t v = 0; v < V; ++v)
    for (int64_t f = 0; f < L; ++f)
      for (int64_t ch = 0; ch < kChannels; ++ch)
        d[((b * V + v) * kChannels + ch) * F + f] = s[((v * L + f) * kP) * 2 + ch];
}

void check_batch(const Tensor& data, const std::vector<int64_t>& lengths, int64_t coords, const char* what) {
  M23_CHECK(data.defined() && data.ndim() == 4 && data.size(2) == 22 && data.size(3) == coords,
            "{}: expected (B, F, 22, {}), got {}", what, coords, shape_str(data));
  M23_CHECK(static_cast<int64_t>(lengths.size()) == data.size(0), "{}: {} lengths for a batch of {}", what,
            lengths.size(), data.size(0));
  for (size_t b = 0; b < lengths.size(); ++b)
    M23_CHECK(lengths[b] >= 2 && lengths[b] <= data.size(1), "{}: length[{}] = {} outside [2, {}]", what, b,
              lengths[b], data.size(1));
}

ViewBatch empty_views(int64_t B, int64_t V, int64_t F, const std::vector<int64_t>& lengths,
                      const std::vector<std::string>& captions) {
  ViewBatch out;
  out.x0 = Tensor::zeros({B, V, kChannels, F});
  out.frame_mask = Tensor::zeros({B, 1, 1, F});
  out.loss_mask = Tensor::zeros({B, V, kChannels, F});
  out.cam = Tensor::zeros({B, V, 5});
  out.lengths = lengths;
  out.captions = captions;
  out.box_sizes.assign(static_cast<size_t>(B), 0.0);
  out.video.assign(static_cast<size_t>(B), 0);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t f = 0; f < lengths[static_cast<size_t>(b)]; ++f) out.frame_mask.data()[b * F + f] = 1.f;
  return out;
}

}  // namespace

ViewBatch views_from_3d(const data::Batch3D& batch, int views, Generator& gen,
                        geometry::Projection projection) {
  check_batch(batch.joints, batch.lengths, 3, "views_from_3d: joints");
  M23_CHECK(views >= 1 && views <= 16, "views_from_3d: views must be in [1, 16], got {}", views);
  const int64_t B = batch.joints.size(0), F = batch.joints.size(1), V = views;
  ViewBatch out = empty_views(B, V, F, batch.lengths, batch.captions);
  out.projection = projection;
  const Tensor joints = batch.joints.contiguous();
  for (int64_t b = 0; b < B; ++b) {
    const int64_t L = batch.lengths[static_cast<size_t>(b)];
    std::vector<Camera> cams;
    if (V == 1) {
      cams.push_back(geometry::sample_pretrain_camera(gen));
    } else {
      geometry::CameraSampling s;
      s.views = views;
      cams = geometry::sample_multiview_cameras(gen, s);
    }
    const Tensor clip = joints.select(0, b).slice(0, 0, L).contiguous();  // (L, 22, 3)
    geometry::LocalMotion2D lm;
    try {
      lm = geometry::local_motion_2d(clip, cams, projection, gen);
    } catch (const Error& e) {
      throw Error(fmt::format(
          "views_from_3d: sample {} ({}): {}", b,
          b < static_cast<int64_t>(batch.names.size()) ? batch.names[static_cast<size_t>(b)] : "", e.what()));
    }
    put_views(out.x0, b, lm.x);
    out.box_sizes[static_cast<size_t>(b)] = lm.box_size;
    const Tensor emb = geometry::camera_embedding(cams);  // (V, 5)
    for (int64_t i = 0; i < V * 5; ++i) out.cam.data()[b * V * 5 + i] = emb.data()[i];
    out.cameras.push_back(std::move(cams));
  }
  // Every channel of every valid frame counts.
  const float* fm = out.frame_mask.data();
  float* lmask = out.loss_mask.data();
  for (int64_t b = 0; b < B; ++b)
    for (int64_t i = 0; i < V * kChannels; ++i)
      for (int64_t f = 0; f < F; ++f) lmask[(b * V * kChannels + i) * F + f] = fm[b * F + f];
  return out;
}

ViewBatch views_from_2d(const data::Batch2D& batch, double min_confidence) {
  check_batch(batch.keypoints, batch.lengths, 2, "views_from_2d: keypoints");
  const int64_t B = batch.keypoints.size(0), F = batch.keypoints.size(1);
  M23_CHECK(batch.confidence.shape() == Shape({B, F, 22}),
            "views_from_2d: confidence must be ({}, {}, 22), got {}", B, F, batch.confidence.shape());
  ViewBatch out = empty_views(B, 1, F, batch.lengths, batch.captions);
  out.video.assign(static_cast<size_t>(B), 1);
  const Tensor kp = batch.keypoints.contiguous(), conf = batch.confidence.contiguous();
  const float *k = kp.data(), *c = conf.data();
  auto ok = [&](int64_t b, int64_t f, int64_t j) {
    return batch.present[static_cast<size_t>(j)] && c[(b * F + f) * 22 + j] > min_confidence;
  };
  for (int64_t b = 0; b < B; ++b) {
    const int64_t L = batch.lengths[static_cast<size_t>(b)];
    // (1, L, 23, 2): the pelvis, joints 1..21, the next frame's pelvis; points that do not count are
    // put on the pelvis, so that they neither move the box nor carry garbage.
    Tensor pts = Tensor::empty({1, L, 23, 2});
    float* p = pts.data();
    Tensor valid = Tensor::zeros({L, kP});
    for (int64_t f = 0; f < L; ++f) {
      const int64_t fn = std::min(f + 1, L - 1);
      const float* root = k + (b * F + f) * 44;
      const bool root_ok = ok(b, f, 0);
      for (int a = 0; a < 2; ++a) p[(f * 23) * 2 + a] = root[a];
      for (int64_t j = 1; j < 22; ++j) {
        const bool use = root_ok && ok(b, f, j);
        for (int a = 0; a < 2; ++a)
          p[(f * 23 + j) * 2 + a] = use ? k[((b * F + f) * 22 + j) * 2 + a] : root[a];
        valid.data()[f * kP + j - 1] = use ? 1.f : 0.f;
      }
      const bool next_ok = root_ok && ok(b, fn, 0);
      for (int a = 0; a < 2; ++a) p[(f * 23 + 22) * 2 + a] = next_ok ? k[(b * F + fn) * 44 + a] : root[a];
      valid.data()[f * kP + kP - 1] = next_ok ? 1.f : 0.f;
    }
    // A crop where every point is on its root (none counts, e.g. the pelvis never confident, or
    // only points that do not move off it) has no box: it stays all zeros with a zero loss mask.
    bool off_root = false;
    for (int64_t f = 0; f < L && !off_root; ++f)
      for (int64_t j = 1; j < 23 && !off_root; ++j)
        off_root = p[(f * 23 + j) * 2] != p[f * 23 * 2] || p[(f * 23 + j) * 2 + 1] != p[f * 23 * 2 + 1];
    if (!off_root) continue;
    geometry::NormalizedKeypoints n;
    try {
      n = geometry::normalize_kp_2d(pts, 0);
    } catch (const Error& e) {
      throw Error(fmt::format(
          "views_from_2d: sample {} ({}): {}", b,
          b < static_cast<int64_t>(batch.names.size()) ? batch.names[static_cast<size_t>(b)] : "", e.what()));
    }
    put_views(out.x0, b, n.kp.slice(2, 1, 23).contiguous());
    out.box_sizes[static_cast<size_t>(b)] = n.box_size;
    float* lm = out.loss_mask.data();
    for (int64_t f = 0; f < L; ++f)
      for (int64_t q = 0; q < kP; ++q)
        for (int a = 0; a < 2; ++a) lm[(b * kChannels + 2 * q + a) * F + f] = valid.data()[f * kP + q];
  }
  return out;
}

Tensor world_noise(const std::vector<std::vector<Camera>>& cameras, int64_t frames, Generator& gen) {
  M23_CHECK(!cameras.empty() && frames >= 1, "world_noise: need cameras and frames >= 1");
  const int64_t B = static_cast<int64_t>(cameras.size()), V = static_cast<int64_t>(cameras[0].size());
  Tensor out = Tensor::empty({B, V, kChannels, frames});
  for (int64_t b = 0; b < B; ++b) {
    M23_CHECK(static_cast<int64_t>(cameras[static_cast<size_t>(b)].size()) == V,
              "world_noise: sample {} has {} cameras, sample 0 has {}", b,
              cameras[static_cast<size_t>(b)].size(), V);
    const Tensor n = randn({frames * kP, 3}, gen);
    const Tensor v2 = geometry::project_world_noise(n, cameras[static_cast<size_t>(b)]);  // (V, F*22, 2)
    put_views(out, b, v2.reshape({V, frames, kP, 2}));
  }
  return out;
}

ChannelStats ChannelStats::estimate(const Tensor& x, const Tensor& mask) {
  M23_CHECK(x.defined() && x.ndim() == 4 && x.size(2) >= 1, "ChannelStats: x must be (B, V, C, F), got {}",
            shape_str(x));
  const Tensor xc = x.contiguous(), mc = mask.expand(x.shape()).contiguous();
  const int64_t BV = x.size(0) * x.size(1), C = x.size(2), F = x.size(3);
  std::vector<double> s(static_cast<size_t>(C), 0), q(static_cast<size_t>(C), 0),
      n(static_cast<size_t>(C), 0);
  for (int64_t r = 0; r < BV; ++r)
    for (int64_t ch = 0; ch < C; ++ch)
      for (int64_t f = 0; f < F; ++f) {
        const int64_t i = (r * C + ch) * F + f;
        if (mc.data()[i] == 0) continue;
        const double v = xc.data()[i];
        s[static_cast<size_t>(ch)] += v;
        q[static_cast<size_t>(ch)] += v * v;
        n[static_cast<size_t>(ch)] += 1;
      }
  ChannelStats st;
  st.mean = Tensor::zeros({C});
  st.std = Tensor::ones({C});
  for (int64_t ch = 0; ch < C; ++ch) {
    M23_CHECK(n[static_cast<size_t>(ch)] >= 2, "ChannelStats: channel {} has {} valid values", ch,
              n[static_cast<size_t>(ch)]);
    const double m = s[static_cast<size_t>(ch)] / n[static_cast<size_t>(ch)];
    const double var = std::max(0.0, q[static_cast<size_t>(ch)] / n[static_cast<size_t>(ch)] - m * m);
    st.mean.data()[ch] = static_cast<float>(m);
    st.std.data()[ch] = std::sqrt(var) < 1e-4 ? 1.f : static_cast<float>(std::sqrt(var));
  }
  return st;
}

int64_t ChannelStats::channels() const { return mean.defined() ? mean.numel() : 0; }

Tensor ChannelStats::normalize(const Tensor& x) const {
  const int64_t C = channels();
  M23_CHECK(x.ndim() == 4 && x.size(2) == C, "ChannelStats::normalize: x must be (B, V, {}, F), got {}", C,
            x.shape());
  return (x - mean.reshape({1, 1, C, 1})) / std.reshape({1, 1, C, 1});
}

Tensor ChannelStats::denormalize(const Tensor& x) const {
  const int64_t C = channels();
  M23_CHECK(x.ndim() == 4 && x.size(2) == C, "ChannelStats::denormalize: x must be (B, V, {}, F), got {}", C,
            x.shape());
  return x * std.reshape({1, 1, C, 1}) + mean.reshape({1, 1, C, 1});
}

void ChannelStats::save(const std::filesystem::path& path) const { save_npy(path, stack({mean, std}, 0)); }

ChannelStats ChannelStats::load(const std::filesystem::path& path) {
  const Tensor t = load_npy(path);
  M23_CHECK(t.shape() == Shape({2, kChannels}), "ChannelStats: {}: expected (2, 44) (mean, std), got {}",
            path.string(), t.shape());
  ChannelStats s;
  s.mean = t.select(0, 0).contiguous();
  s.std = t.select(0, 1).contiguous();
  for (int ch = 0; ch < kChannels; ++ch)
    M23_CHECK(std::isfinite(s.mean.data()[ch]) && s.std.data()[ch] > 0 && std::isfinite(s.std.data()[ch]),
              "ChannelStats: {}: channel {} has mean {} std {}", path.string(), ch, s.mean.data()[ch],
              s.std.data()[ch]);
  return s;
}

}  // namespace m23::pipeline
