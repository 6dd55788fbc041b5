#pragma once
// The virtual cameras of Motion-2-to-3 (../shared/SPEC.md §2), their intrinsics, the relative camera
// embedding of the multi-view model and a JSON file format for a set of cameras.
//
// A camera looks at its `target` from `distance`, azimuth h and elevation e (the published code's
// get_camera_mat_zface):
//   position  = target + (-sin h cos e d, sin e d, -cos h cos e d)
//   R_c2w     = R_y(h) R_x(e) R_z(pi)        (columns: camera x right, y down, z forward, OpenCV)
//   world-to-camera: X_c = R_c2w^T (X - position)
// so the target lands on the optical axis at depth `distance`, i.e. on the principal point. "The
// cameras follow the root" means target = root[t] at every frame; the 2D local motion
// (geometry/local_motion.h) gets that by projecting root-relative joints into cameras whose target
// is the origin.
//
// Intrinsics: f = 224 sqrt(2), c = 112 (a 224-pixel patch, the published code's
// generate_camera_intrinsics). Orthographic: u = f x_c + c_x, v = f y_c + c_y; perspective:
// u = f x_c / z_c + c_x, v = f y_c / z_c + c_y.
#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::geometry {

enum class Projection { Orthographic, Perspective };

// "orthographic" / "perspective"; parse_projection throws naming `context` on anything else.
const char* projection_name(Projection p);
Projection parse_projection(const std::string& name, const std::string& context = "projection");

// Named defaults of SPEC §1-§2.
inline constexpr double kPatchSize = 224.0;
inline constexpr double kFocal = 316.78383797157329;  // 224 * sqrt(2)
inline constexpr double kPrincipal = 112.0;           // 224 / 2
inline constexpr double kCameraDistance = 4.5;        // multi-view stage
inline constexpr double kMultiviewElevationDeg = 5.0;
inline constexpr int kMultiviewViews = 4;
inline constexpr double kPretrainElevationMaxDeg = 30.0;  // 2D pretraining: elevation U(-30, 30)

struct Intrinsics {
  double focal = kFocal;
  double cx = kPrincipal, cy = kPrincipal;
};

class Camera {
 public:
  Camera() : Camera(0.0, 0.0, kCameraDistance) {}
  // Angles in radians; distance > 0 (throws otherwise, or on non-finite values).
  Camera(double azimuth, double elevation, double distance,
         const Eigen::Vector3d& target = Eigen::Vector3d::Zero(), const Intrinsics& intrinsics = {});

  double azimuth() const { return azimuth_; }      // h, radians
  double elevation() const { return elevation_; }  // e, radians
  double distance() const { return distance_; }
  const Eigen::Vector3d& target() const { return target_; }
  const Intrinsics& intrinsics() const { return intrinsics_; }

  const Eigen::Vector3d& position() const { return position_; }   // camera centre, world
  const Eigen::Matrix3d& rotation_c2w() const { return r_c2w_; }  // R_y(h) R_x(e) R_z(pi)
  Eigen::Matrix3d rotation_w2c() const { return r_c2w_.transpose(); }
  // 4x4 world-to-camera [R^T | -R^T position] (the published code's T_w2c).
  Eigen::Matrix4d world_to_camera() const;
  Eigen::Matrix4d camera_to_world() const;

  Eigen::Vector3d to_camera(const Eigen::Vector3d& x_world) const {
    return r_c2w_.transpose() * (x_world - position_);
  }
  // Pixel coordinates of a world point. Perspective: throws if the point is not in front of the
  // camera (z_c <= 1e-6).
  Eigen::Vector2d project(const Eigen::Vector3d& x_world, Projection p) const;

  // The same camera looking at another target (cameras that follow the root).
  Camera retargeted(const Eigen::Vector3d& target) const;

 private:
  double azimuth_, elevation_, distance_;
  Eigen::Vector3d target_;
  Intrinsics intrinsics_;
  Eigen::Vector3d position_;
  Eigen::Matrix3d r_c2w_;
};

// A set of V cameras with one projection model: what `m23-data project` writes beside its output.
// `kp_box_size` is the normalize_kp_2d box size S in pixels (0 when the 2D data are not
// normalised), `representation` says what the 2D file holds ("joints": every joint projected;
// "local_motion": the 22-point local motion with next root of SPEC §1, normalised), and `origin` is
// root[0] of the clip, which the local motion does not contain.
struct CameraSet {
  Projection projection = Projection::Orthographic;
  std::vector<Camera> cameras;
  std::string representation = "joints";
  double kp_box_size = 0.0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();

  int64_t size() const { return static_cast<int64_t>(cameras.size()); }
};

struct CameraSampling {
  int views = kMultiviewViews;
  double distance = kCameraDistance;
  double elevation_deg = kMultiviewElevationDeg;
  Intrinsics intrinsics = {};
  // The azimuth from one view to the next, degrees; 0: 360 / V, the published ring (SPEC §2).
  double azimuth_step_deg = 0;
};

// The multi-view stage's cameras: phi0 ~ U(0, 2 pi) from `gen` (one draw), then
// phi_i = phi0 + i * 2 pi / V (or i * azimuth_step_deg), fixed elevation, all looking at `target`.
std::vector<Camera> sample_multiview_cameras(Generator& gen, const CameraSampling& opt = {},
                                             const Eigen::Vector3d& target = Eigen::Vector3d::Zero());
// The 2D pretraining camera: azimuth U(0, 2 pi), elevation U(-30, 30) degrees (two draws).
Camera sample_pretrain_camera(Generator& gen, double distance = kCameraDistance,
                              const Intrinsics& intrinsics = {},
                              double max_elevation_deg = kPretrainElevationMaxDeg);

// The 5-d relative camera embedding of the multi-view model, (V, 5): for each camera, spherical
// coordinates of its position relative to its target (theta from +y, phi = atan2(z, x), r), then
// [theta - theta_0, sin(dphi), cos(dphi), r - r_0, scale] with dphi = (phi - phi_0) mod 2 pi.
// scale is 1 for the orthographic model; the published code's perspective training data put the
// normalisation box S / 200 there instead.
Tensor camera_embedding(const std::vector<Camera>& cameras, float scale = 1.0f);

// JSON: {"format": "m23-cameras", "version": 1, "projection": "orthographic",
//        "representation": "local_motion", "kp_box_size": 250.1, "origin": [x, y, z],
//        "cameras": [{"azimuth_deg": .., "elevation_deg": .., "distance": 4.5,
//                     "target": [0, 0, 0], "focal": 316.78, "cx": 112, "cy": 112}, ...]}
// Angles are stored in degrees. Reading checks every field (type, finiteness, distance > 0,
// focal > 0, at least one camera) and names the file and the field in its errors.
std::string cameras_to_json(const CameraSet& set);
CameraSet cameras_from_json(const std::string& text, const std::string& source = "<memory>");
void save_cameras(const std::filesystem::path& path, const CameraSet& set);  // atomic
CameraSet load_cameras(const std::filesystem::path& path);

}  // namespace m23::geometry
