#include "eval/pose_tests.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <numbers>

#include "tensor/error.h"

namespace m23::eval {

namespace {

using V3 = Eigen::Vector3d;
constexpr int kJ = 22;
enum Joint : int {
  kPelvis = 0,
  kLHip = 1,
  kSpine1 = 3,
  kLKnee = 4,
  kSpine2 = 6,
  kLAnkle = 7,
  kRAnkle = 8,
  kSpine3 = 9,
  kNeck = 12,
  kHead = 15,
  kLShoulder = 16,
  kRShoulder = 17,
  kLWrist = 20,
  kRWrist = 21,
};

struct Motion {
  int64_t frames = 0;
  double fps = 0;
  std::vector<V3> p;  // p[t * 22 + j]
  const V3& at(int64_t t, int j) const { return p[static_cast<size_t>(t * kJ + j)]; }
};

Motion read_motion(const Tensor& joints, double fps, const char* where) {
  M23_CHECK(joints.defined(), "{}: an undefined tensor", where);
  M23_CHECK(joints.ndim() == 3 && joints.size(1) == kJ && joints.size(2) == 3,
            "{}: joints must be (F, 22, 3), got {}", where, joints.shape());
  M23_CHECK(std::isfinite(fps) && fps > 0, "{}: fps {} must be finite and > 0", where, fps);
  Motion m;
  m.frames = joints.size(0);
  m.fps = fps;
  M23_CHECK(m.frames >= 4, "{}: {} frames, at least 4 are needed", where, m.frames);
  const Tensor c = joints.contiguous();
  const float* d = c.data();
  m.p.resize(static_cast<size_t>(m.frames * kJ));
  for (int64_t i = 0; i < m.frames * kJ; ++i) {
    const float* q = d + i * 3;
    M23_CHECK(std::isfinite(q[0]) && std::isfinite(q[1]) && std::isfinite(q[2]),
              "{}: frame {}, joint {} is not finite", where, i / kJ, i % kJ);
    m.p[static_cast<size_t>(i)] = V3(q[0], q[1], q[2]);
  }
  return m;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double height_of(const Motion& m) {
  static constexpr std::array<int, 6> kChain = {kPelvis, kSpine1, kSpine2, kSpine3, kNeck, kHead};
  std::vector<double> h(static_cast<size_t>(m.frames));
  for (int64_t t = 0; t < m.frames; ++t) {
    double s = (m.at(t, kLHip) - m.at(t, kLKnee)).norm() + (m.at(t, kLKnee) - m.at(t, kLAnkle)).norm();
    for (size_t k = 0; k + 1 < kChain.size(); ++k) s += (m.at(t, kChain[k + 1]) - m.at(t, kChain[k])).norm();
    h[static_cast<size_t>(t)] = s + 0.18;
  }
  return median(std::move(h));
}

double horizontal(const V3& v) { return std::hypot(v.x(), v.z()); }
double shoulders_y(const Motion& m, int64_t t) {
  return 0.5 * (m.at(t, kLShoulder).y() + m.at(t, kRShoulder).y());
}
double elevation_deg(const V3& v) { return std::atan2(v.y(), horizontal(v)) * 180.0 / std::numbers::pi; }
V3 front(const Motion& m, int64_t t) {
  const V3 left = m.at(t, kLShoulder) - m.at(t, kRShoulder);
  const V3 up = m.at(t, kNeck) - m.at(t, kPelvis);
  return left.cross(up);
}
double spread(const Motion& m, int64_t t) { return horizontal(m.at(t, kLAnkle) - m.at(t, kRAnkle)); }

// The phases of a per-frame state (0 = neither): runs of >= 2 frames of a non-zero state, merged
// when the same state follows across frames of state 0 or shorter runs; with the frame each begins.
struct Phase {
  int state = 0;
  int64_t start = 0;
};
std::vector<Phase> phase_runs(const std::vector<int>& state) {
  std::vector<Phase> out;
  size_t i = 0;
  while (i < state.size()) {
    size_t j = i;
    while (j < state.size() && state[j] == state[i]) ++j;
    if (state[i] != 0 && j - i >= 2 && (out.empty() || out.back().state != state[i]))
      out.push_back({state[i], static_cast<int64_t>(i)});
    i = j;
  }
  return out;
}
std::vector<int> phases(const std::vector<int>& state) {
  std::vector<int> out;
  for (const Phase& p : phase_runs(state)) out.push_back(p.state);
  return out;
}

bool contains_sequence(const std::vector<int>& seq, const std::vector<int>& pattern) {
  size_t k = 0;
  for (int s : seq)
    if (k < pattern.size() && s == pattern[k]) ++k;
  return k == pattern.size();
}

std::string phase_string(const std::vector<int>& seq, const char* letters) {
  std::string s;
  for (int x : seq) s += letters[x];
  return s.empty() ? "-" : s;
}

// Largest drop of y below an earlier frame followed by a rise after the same frame: returns
// (drop, rise) at the frame that maximises min(drop, rise), restricted to frames where ok(t).
struct DipResult {
  double drop = 0, rise = 0;
  int64_t at = -1;
};
DipResult best_dip(const std::vector<double>& y, const std::function<bool(int64_t)>& ok = nullptr) {
  const int64_t F = static_cast<int64_t>(y.size());
  std::vector<double> before(y.size()), after(y.size());
  double mx = -1e300;
  for (int64_t t = 0; t < F; ++t)
    before[static_cast<size_t>(t)] = mx = std::max(mx, y[static_cast<size_t>(t)]);
  mx = -1e300;
  for (int64_t t = F - 1; t >= 0; --t)
    after[static_cast<size_t>(t)] = mx = std::max(mx, y[static_cast<size_t>(t)]);
  DipResult best;
  double score = -1e300;
  for (int64_t t = 0; t < F; ++t) {
    if (ok && !ok(t)) continue;
    const size_t u = static_cast<size_t>(t);
    const double drop = before[u] - y[u], rise = after[u] - y[u];
    if (std::min(drop, rise) > score) {
      score = std::min(drop, rise);
      best = {drop, rise, t};
    }
  }
  return best;
}

PoseCheck jumping_jacks(const Motion& m, double H) {
  std::vector<int> state(static_cast<size_t>(m.frames));
  int64_t open = 0, closed = 0;
  for (int64_t t = 0; t < m.frames; ++t) {
    const double head = m.at(t, kHead).y(), sh = shoulders_y(m, t);
    const double lw = m.at(t, kLWrist).y(), rw = m.at(t, kRWrist).y(), s = spread(m, t);
    int st = 0;
    if (lw > head && rw > head && s > 0.25 * H) st = 1;
    if (lw < sh && rw < sh && s < 0.18 * H) st = 2;
    state[static_cast<size_t>(t)] = st;
    open += st == 1;
    closed += st == 2;
  }
  const std::vector<Phase> runs = phase_runs(state);
  std::vector<int> ph;
  for (const Phase& p : runs) ph.push_back(p.state);
  // The rhythm: from one open phase to the next (a closed one between) at most 2 s.
  double longest = 0;
  int64_t cycles = 0, last_open = -1;
  for (const Phase& p : runs)
    if (p.state == 1) {
      if (last_open >= 0) {
        longest = std::max(longest, static_cast<double>(p.start - last_open) / m.fps);
        ++cycles;
      }
      last_open = p.start;
    }
  const bool pass = contains_sequence(ph, {1, 2, 1}) && longest <= 2.0;
  return {pass, fmt::format("open frames {}, closed frames {}, phases {}, {} cycles, the longest {:.2f} s",
                            open, closed, phase_string(ph, "-OC"), cycles, longest)};
}

PoseCheck squat(const Motion& m, double H) {
  std::vector<double> y(static_cast<size_t>(m.frames));
  for (int64_t t = 0; t < m.frames; ++t) y[static_cast<size_t>(t)] = m.at(t, kPelvis).y();
  const auto upright = [&](int64_t t) {
    return m.at(t, kNeck).y() - m.at(t, kPelvis).y() >= 0.15 * H &&
           std::min(m.at(t, kLAnkle).y(), m.at(t, kRAnkle).y()) < 0.15;
  };
  const DipResult d = best_dip(y, upright);
  const bool pass = d.at >= 0 && d.drop >= 0.25 * H && d.rise >= 0.25 * H;
  return {pass, d.at < 0 ? std::string("no frame with the trunk up and a foot on the floor")
                         : fmt::format("pelvis drop {:.2f} H, rise {:.2f} H (frame {})", d.drop / H,
                                       d.rise / H, d.at)};
}

PoseCheck pushup(const Motion& m, double H) {
  std::vector<double> y;
  int64_t prone = 0;
  for (int64_t t = 0; t < m.frames; ++t) {
    const V3 feet = 0.5 * (m.at(t, kLAnkle) + m.at(t, kRAnkle));
    const V3 body = m.at(t, kNeck) - feet;
    const V3 f = front(m, t);
    if (std::abs(elevation_deg(body)) < 30 && f.y() < -0.5 * f.norm()) {
      ++prone;
      y.push_back(m.at(t, kNeck).y());
    }
  }
  const double share = static_cast<double>(prone) / static_cast<double>(m.frames);
  const DipResult d = y.size() >= 3 ? best_dip(y) : DipResult{};
  const bool pass = share >= 0.6 && d.drop >= 0.06 * H && d.rise >= 0.06 * H;
  return {pass,
          fmt::format("prone (near horizontal, face down) {:.0f}% of frames, neck down {:.2f} H, up {:.2f} H",
                      100 * share, d.drop / H, d.rise / H)};
}

PoseCheck situp(const Motion& m, double H) {
  std::vector<int> state(static_cast<size_t>(m.frames));
  int64_t low = 0;
  for (int64_t t = 0; t < m.frames; ++t) {
    low += m.at(t, kPelvis).y() < 0.25 * H;
    const double e = elevation_deg(m.at(t, kNeck) - m.at(t, kPelvis));
    const V3 f = front(m, t);
    int st = 0;
    if (e < 30 && f.y() > 0.5 * f.norm()) st = 1;  // lying on the back
    if (e > 55) st = 2;                            // sitting up
    state[static_cast<size_t>(t)] = st;
  }
  const double share = static_cast<double>(low) / static_cast<double>(m.frames);
  const std::vector<int> ph = phases(state);
  const bool pass = share >= 0.6 && (contains_sequence(ph, {1, 2, 1}) || contains_sequence(ph, {2, 1, 2}));
  return {pass, fmt::format("pelvis low {:.0f}% of frames, phases {} (L lying face up, S sitting up)",
                            100 * share, phase_string(ph, "-LS"))};
}

PoseCheck golf_swing(const Motion& m, double H) {
  int64_t together = 0;
  double travel = 0;
  std::vector<int> state(static_cast<size_t>(m.frames));
  for (int64_t t = 0; t < m.frames; ++t) {
    together += (m.at(t, kLWrist) - m.at(t, kRWrist)).norm() < 0.15 * H;
    for (int a : {kLAnkle, kRAnkle}) travel = std::max(travel, horizontal(m.at(t, a) - m.at(0, a)));
    const double mid = 0.5 * (m.at(t, kLWrist).y() + m.at(t, kRWrist).y());
    state[static_cast<size_t>(t)] = mid < m.at(t, kPelvis).y() ? 1 : mid > shoulders_y(m, t) ? 2 : 0;
  }
  const double share = static_cast<double>(together) / static_cast<double>(m.frames);
  const std::vector<int> ph = phases(state);
  const bool pass = share >= 0.6 && travel < 0.2 * H && contains_sequence(ph, {1, 2, 1});
  return {pass,
          fmt::format("hands together {:.0f}% of frames, feet travel {:.2f} H, hands phases {} (L below the "
                      "pelvis, H above the shoulders)",
                      100 * share, travel / H, phase_string(ph, "-LH"))};
}

PoseCheck tennis_serve(const Motion& m, double H) {
  const int64_t within = static_cast<int64_t>(std::lround(0.5 * m.fps));
  const int64_t toss = static_cast<int64_t>(std::lround(2.0 * m.fps));
  double best_reach = -1e300;
  for (int hand : {kLWrist, kRWrist}) {
    const int other = hand == kLWrist ? kRWrist : kLWrist;
    for (int64_t t = 0; t < m.frames; ++t) {
      const double reach = m.at(t, hand).y() - m.at(t, kHead).y();
      best_reach = std::max(best_reach, reach);
      // The hit: the arm high above the head and the other wrist well below it (not both hands raised).
      if (reach < 0.25 * H || m.at(t, hand).y() - m.at(t, other).y() < 0.15 * H) continue;
      bool through = false, tossed = false;
      for (int64_t u = t + 1; u < std::min(m.frames, t + within + 1) && !through; ++u)
        through = m.at(u, hand).y() < shoulders_y(m, u);
      for (int64_t u = std::max<int64_t>(0, t - toss); u <= t && !tossed; ++u)
        tossed = m.at(u, other).y() > shoulders_y(m, u);
      if (through && tossed)
        return {
            true,
            fmt::format("{} wrist {:.2f} H above the head at frame {} (the other lower), below the shoulders "
                        "within 0.5 s, the other above the shoulders before",
                        hand == kLWrist ? "left" : "right", reach / H, t)};
    }
  }
  return {false, fmt::format("highest wrist {:.2f} H above the head; no hit with a swing through and a toss",
                             best_reach / H)};
}

}  // namespace

const std::vector<std::string>& pose_test_names() {
  static const std::vector<std::string> n = {"jumping_jacks", "squat",      "pushup",
                                             "situp",         "golf_swing", "tennis_serve"};
  return n;
}

PoseTest pose_test(std::string_view name) {
  const auto& n = pose_test_names();
  for (size_t i = 0; i < n.size(); ++i)
    if (n[i] == name) return static_cast<PoseTest>(i);
  std::string known;
  for (const auto& s : n) known += (known.empty() ? "" : ", ") + s;
  throw Error(fmt::format("pose_test: unknown test '{}' (known: {})", name, known));
}

const char* pose_test_name(PoseTest test) { return pose_test_names()[static_cast<size_t>(test)].c_str(); }

double standing_height(const Tensor& joints) {
  return height_of(read_motion(joints, 1.0, "standing_height"));
}

PoseCheck check_pose(PoseTest test, const Tensor& joints, double fps) {
  const Motion m = read_motion(joints, fps, "check_pose");
  const double H = height_of(m);
  switch (test) {
    case PoseTest::JumpingJacks:
      return jumping_jacks(m, H);
    case PoseTest::Squat:
      return squat(m, H);
    case PoseTest::PushUp:
      return pushup(m, H);
    case PoseTest::SitUp:
      return situp(m, H);
    case PoseTest::GolfSwing:
      return golf_swing(m, H);
    case PoseTest::TennisServe:
      return tennis_serve(m, H);
  }
  throw Error("check_pose: unknown test");
}

Gait measure_gait(const Tensor& joints, double fps) {
  const Motion m = read_motion(joints, fps, "measure_gait");
  const V3 disp = m.at(m.frames - 1, kPelvis) - m.at(0, kPelvis);
  const double dist = horizontal(disp);
  Gait g;
  const double seconds = static_cast<double>(m.frames - 1) / fps;
  g.speed = dist / seconds;
  if (dist > 1e-6) {
    const V3 dir = V3(disp.x(), 0, disp.z()) / dist;
    int sign = 0;
    for (int64_t t = 0; t < m.frames; ++t) {
      const double lead = (m.at(t, kLAnkle) - m.at(t, kRAnkle)).dot(dir);
      const int s = lead > 0.05 ? 1 : lead < -0.05 ? -1 : 0;
      if (s != 0 && sign != 0 && s != sign) ++g.steps;
      if (s != 0) sign = s;
    }
  }
  g.step_length = g.steps ? dist / static_cast<double>(g.steps) : 0;
  g.cadence = static_cast<double>(g.steps) / seconds * 60.0;
  return g;
}

}  // namespace m23::eval
