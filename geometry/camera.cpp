#include "geometry/camera.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

#include "tensor/error.h"
#include "tensor/io_common.h"

namespace m23::geometry {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

Eigen::Matrix3d rot_x(double a) {
  Eigen::Matrix3d r;
  r << 1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a);
  return r;
}
Eigen::Matrix3d rot_y(double a) {
  Eigen::Matrix3d r;
  r << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a);
  return r;
}

}  // namespace

const char* projection_name(Projection p) {
  return p == Projection::Orthographic ? "orthographic" : "perspective";
}

Projection parse_projection(const std::string& name, const std::string& context) {
  if (name == "orthographic") return Projection::Orthographic;
  if (name == "perspective") return Projection::Perspective;
  throw Error(
      fmt::format("{}: unknown projection '{}' (expected 'orthographic' or 'perspective')", context, name));
}

Camera::Camera(double azimuth, double elevation, double distance, const Eigen::Vector3d& target,
               const Intrinsics& intrinsics)
    : azimuth_(azimuth),
      elevation_(elevation),
      distance_(distance),
      target_(target),
      intrinsics_(intrinsics) {
  M23_CHECK(std::isfinite(azimuth) && std::isfinite(elevation),
            "Camera: azimuth {} / elevation {} not finite", azimuth, elevation);
  M23_CHECK(std::abs(elevation) < kPi / 2, "Camera: elevation {} rad must be within (-90, 90) degrees",
            elevation);
  M23_CHECK(std::isfinite(distance) && distance > 0, "Camera: distance {} must be > 0", distance);
  M23_CHECK(target.allFinite(), "Camera: target ({}, {}, {}) not finite", target.x(), target.y(), target.z());
  M23_CHECK(std::isfinite(intrinsics.focal) && intrinsics.focal > 0, "Camera: focal {} must be > 0",
            intrinsics.focal);
  M23_CHECK(std::isfinite(intrinsics.cx) && std::isfinite(intrinsics.cy),
            "Camera: principal point not finite");
  const Eigen::Matrix3d rz_pi = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  r_c2w_ = rot_y(azimuth) * rot_x(elevation) * rz_pi;
  const double ce = std::cos(elevation), se = std::sin(elevation);
  position_ = target + distance * Eigen::Vector3d(-std::sin(azimuth) * ce, se, -std::cos(azimuth) * ce);
}

Eigen::Matrix4d Camera::camera_to_world() const {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() = r_c2w_;
  t.topRightCorner<3, 1>() = position_;
  return t;
}

Eigen::Matrix4d Camera::world_to_camera() const {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() = r_c2w_.transpose();
  t.topRightCorner<3, 1>() = -(r_c2w_.transpose() * position_);
  return t;
}

Eigen::Vector2d Camera::project(const Eigen::Vector3d& x_world, Projection p) const {
  const Eigen::Vector3d c = to_camera(x_world);
  const double f = intrinsics_.focal;
  if (p == Projection::Orthographic) return {f * c.x() + intrinsics_.cx, f * c.y() + intrinsics_.cy};
  M23_CHECK(c.z() > 1e-6,
            "Camera::project: point ({}, {}, {}) is not in front of the perspective camera (depth {})",
            x_world.x(), x_world.y(), x_world.z(), c.z());
  return {f * c.x() / c.z() + intrinsics_.cx, f * c.y() / c.z() + intrinsics_.cy};
}

Camera Camera::retargeted(const Eigen::Vector3d& target) const {
  return Camera(azimuth_, elevation_, distance_, target, intrinsics_);
}

std::vector<Camera> sample_multiview_cameras(Generator& gen, const CameraSampling& opt,
                                             const Eigen::Vector3d& target) {
  M23_CHECK(opt.views >= 1, "sample_multiview_cameras: views = {} must be >= 1", opt.views);
  M23_CHECK(std::isfinite(opt.azimuth_step_deg) && opt.azimuth_step_deg >= 0 && opt.azimuth_step_deg <= 360,
            "sample_multiview_cameras: azimuth step {} degrees is not in [0, 360]", opt.azimuth_step_deg);
  const double phi0 = 2.0 * kPi * static_cast<double>(uniform_at(gen.seed(), gen.reserve(1)));
  std::vector<Camera> cams;
  cams.reserve(static_cast<size_t>(opt.views));
  for (int i = 0; i < opt.views; ++i) {
    const double phi =
        opt.azimuth_step_deg > 0 ? phi0 + opt.azimuth_step_deg * kDeg * i : phi0 + 2.0 * kPi * i / opt.views;
    cams.emplace_back(phi, opt.elevation_deg * kDeg, opt.distance, target, opt.intrinsics);
  }
  return cams;
}

Camera sample_pretrain_camera(Generator& gen, double distance, const Intrinsics& intrinsics,
                              double max_elevation_deg) {
  const uint64_t first = gen.reserve(2);
  const double u0 = uniform_at(gen.seed(), first), u1 = uniform_at(gen.seed(), first + 1);
  return Camera(2.0 * kPi * u0, (2.0 * u1 - 1.0) * max_elevation_deg * kDeg, distance,
                Eigen::Vector3d::Zero(), intrinsics);
}

Tensor camera_embedding(const std::vector<Camera>& cameras, float scale) {
  M23_CHECK(!cameras.empty(), "camera_embedding: no cameras");
  const int64_t v = static_cast<int64_t>(cameras.size());
  Tensor out = Tensor::empty({v, 5});
  float* o = out.data();
  double theta0 = 0, phi0 = 0, r0 = 0;
  for (int64_t i = 0; i < v; ++i) {
    const Eigen::Vector3d p =
        cameras[static_cast<size_t>(i)].position() - cameras[static_cast<size_t>(i)].target();
    const double xz = std::sqrt(p.x() * p.x() + p.z() * p.z());
    const double r = p.norm(), theta = std::atan2(xz, p.y()), phi = std::atan2(p.z(), p.x());
    if (i == 0) theta0 = theta, phi0 = phi, r0 = r;
    double dphi = std::fmod(phi - phi0, 2.0 * kPi);
    if (dphi < 0) dphi += 2.0 * kPi;  // Python's % (the sign of the divisor)
    o[i * 5 + 0] = static_cast<float>(theta - theta0);
    o[i * 5 + 1] = static_cast<float>(std::sin(dphi));
    o[i * 5 + 2] = static_cast<float>(std::cos(dphi));
    o[i * 5 + 3] = static_cast<float>(r - r0);
    o[i * 5 + 4] = scale;
  }
  return out;
}

// ---- JSON ----

namespace {

using nlohmann::json;

json vec3(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

struct Reader {
  const std::string& source;

  [[noreturn]] void fail(const std::string& where, const std::string& problem) const {
    throw Error(fmt::format("cameras: {}: {}: {}", source, where, problem));
  }
  const json& field(const json& obj, const char* key, const std::string& where) const {
    if (!obj.is_object()) fail(where, "is not a JSON object");
    const auto it = obj.find(key);
    if (it == obj.end()) fail(where, fmt::format("missing field '{}'", key));
    return *it;
  }
  double number(const json& obj, const char* key, const std::string& where) const {
    const json& v = field(obj, key, where);
    if (!v.is_number()) fail(where + "." + key, fmt::format("expected a number, got {}", v.dump()));
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(where + "." + key, "not finite");
    return d;
  }
  double number_or(const json& obj, const char* key, const std::string& where, double def) const {
    return obj.contains(key) ? number(obj, key, where) : def;
  }
  Eigen::Vector3d vector3(const json& obj, const char* key, const std::string& where) const {
    const json& v = field(obj, key, where);
    if (!v.is_array() || v.size() != 3)
      fail(where + "." + key, fmt::format("expected [x, y, z], got {}", v.dump()));
    Eigen::Vector3d out;
    for (int i = 0; i < 3; ++i) {
      if (!v[static_cast<size_t>(i)].is_number())
        fail(where + "." + key, fmt::format("expected numbers, got {}", v.dump()));
      out[i] = v[static_cast<size_t>(i)].get<double>();
      if (!std::isfinite(out[i])) fail(where + "." + key, "not finite");
    }
    return out;
  }
  std::string string(const json& obj, const char* key, const std::string& where) const {
    const json& v = field(obj, key, where);
    if (!v.is_string()) fail(where + "." + key, fmt::format("expected a string, got {}", v.dump()));
    return v.get<std::string>();
  }
};

}  // namespace

std::string cameras_to_json(const CameraSet& set) {
  json cams = json::array();
  for (const Camera& c : set.cameras) {
    cams.push_back({{"azimuth_deg", c.azimuth() / kDeg},
                    {"elevation_deg", c.elevation() / kDeg},
                    {"distance", c.distance()},
                    {"target", vec3(c.target())},
                    {"focal", c.intrinsics().focal},
                    {"cx", c.intrinsics().cx},
                    {"cy", c.intrinsics().cy}});
  }
  json j = {{"format", "m23-cameras"},
            {"version", 1},
            {"projection", projection_name(set.projection)},
            {"representation", set.representation},
            {"kp_box_size", set.kp_box_size},
            {"origin", vec3(set.origin)},
            {"cameras", cams}};
  return j.dump(2) + "\n";
}

CameraSet cameras_from_json(const std::string& text, const std::string& source) {
  const Reader rd{source};
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    rd.fail("parse", e.what());
  }
  if (!j.is_object()) rd.fail("top level", "is not a JSON object");
  if (rd.string(j, "format", "top level") != "m23-cameras") rd.fail("format", "is not 'm23-cameras'");
  const double version = rd.number(j, "version", "top level");
  if (version != 1) rd.fail("version", fmt::format("unsupported version {}", version));
  CameraSet set;
  try {
    set.projection = parse_projection(rd.string(j, "projection", "top level"), "projection");
  } catch (const Error& e) {
    rd.fail("projection", e.what());
  }
  set.representation = j.contains("representation") ? rd.string(j, "representation", "top level") : "joints";
  if (set.representation != "joints" && set.representation != "local_motion")
    rd.fail("representation", fmt::format("'{}' is neither 'joints' nor 'local_motion'", set.representation));
  set.kp_box_size = rd.number_or(j, "kp_box_size", "top level", 0.0);
  if (set.kp_box_size < 0) rd.fail("kp_box_size", "must be >= 0");
  if (j.contains("origin")) set.origin = rd.vector3(j, "origin", "top level");
  const json& cams = rd.field(j, "cameras", "top level");
  if (!cams.is_array() || cams.empty()) rd.fail("cameras", "expected a non-empty array of cameras");
  for (size_t i = 0; i < cams.size(); ++i) {
    const std::string where = fmt::format("cameras[{}]", i);
    const json& c = cams[i];
    Intrinsics k;
    k.focal = rd.number_or(c, "focal", where, kFocal);
    k.cx = rd.number_or(c, "cx", where, kPrincipal);
    k.cy = rd.number_or(c, "cy", where, kPrincipal);
    const double az = rd.number(c, "azimuth_deg", where), el = rd.number(c, "elevation_deg", where);
    const double d = rd.number(c, "distance", where);
    const Eigen::Vector3d target =
        c.contains("target") ? rd.vector3(c, "target", where) : Eigen::Vector3d::Zero();
    try {
      set.cameras.emplace_back(az * kDeg, el * kDeg, d, target, k);
    } catch (const Error& e) {
      rd.fail(where, e.what());
    }
  }
  return set;
}

void save_cameras(const std::filesystem::path& path, const CameraSet& set) {
  const std::string text = cameras_to_json(set);
  io_detail::write_file_atomic(path, "save_cameras",
                               [&](io_detail::FileSink& out) { out.write(text.data(), text.size()); });
}

CameraSet load_cameras(const std::filesystem::path& path) {
  return cameras_from_json(read_text_file_bounded(path, "load_cameras"), path.string());
}

}  // namespace m23::geometry
