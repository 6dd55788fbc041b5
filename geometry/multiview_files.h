#pragma once
// What `m23-data project` and `m23-data triangulate` do, as functions (the commands in
// apps/data/cmd_project.cpp and cmd_triangulate.cpp only parse options and call these).
//
//   project:     joints (F, 22, 3) .npy -> 2D (V, F, 22, 2) .npy + a cameras JSON beside it
//                (OUT.npy -> OUT.cameras.json, geometry/camera.h). Mode "local_motion" (default):
//                the normalised 2D local motion with next root of SPEC §1 in cameras that follow
//                the root (what the model sees); the JSON keeps the box size S and root[0], so
//                triangulate gives the joints back. Mode "joints": every joint projected, in
//                pixels, by fixed cameras around the clip's mean root position.
//   triangulate: 2D .npy + cameras JSON -> joints (F, 22, 3) (local motion: SPEC §5 recovery;
//                joints: per-point triangulation, (F, J, 3)).
// Every input is checked before anything is written; outputs are written atomically, and if the
// second file cannot be written the first is removed again, so a failure leaves no output.
#include <cstdint>
#include <filesystem>
#include <string>

#include "geometry/camera.h"

namespace m23::geometry {

struct ProjectOptions {
  int views = kMultiviewViews;
  uint64_t seed = 0;
  Projection projection = Projection::Orthographic;
  std::string mode = "local_motion";  // or "joints"
  double distance = kCameraDistance;
  double elevation_deg = kMultiviewElevationDeg;
};

// OUT.npy -> OUT.cameras.json (any other name: NAME + ".cameras.json").
std::filesystem::path cameras_path_for(const std::filesystem::path& out_npy);

// Returns the cameras it wrote.
CameraSet project_file(const std::filesystem::path& in_npy, const std::filesystem::path& out_npy,
                       const ProjectOptions& opt);

struct TriangulateFileOptions {
  bool height_normalization = false;  // local motion only: SPEC §5's per-frame scale to 1.6787 m
};
// Returns the shape written.
Shape triangulate_file(const std::filesystem::path& in2d_npy, const std::filesystem::path& cameras_json,
                       const std::filesystem::path& out_npy, const TriangulateFileOptions& opt = {});

}  // namespace m23::geometry
