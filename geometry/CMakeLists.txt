# m23_geometry: skeleton, rotations, kinematics, cameras, projection, triangulation, HumanML3D
# features, motion file formats (docs/ARCHITECTURE.md). Needs no autodiff: tensor/ for bulk arrays,
# Eigen for small linear algebra. Each area lists its sources in its own block.
add_library(m23_geometry STATIC
  # skeleton, rotations, kinematics, resampling, HumanML3D features
  rotation.cpp
  frame_array.cpp
  skeleton.cpp
  kinematics.cpp
  skeleton_fit.cpp
  resample.cpp
  humanml3d.cpp
  # cameras, projection, 2D local motion, triangulation, recovery
  camera.cpp
  projection.cpp
  local_motion.cpp
  triangulation.cpp
  multiview_files.cpp
  # formats: BVH, ASF/AMC, 2D keypoint sets, retargeting
  text_lines.cpp
  bvh.cpp
  bvh_smpl.cpp
  retarget.cpp
  amc.cpp
  keypoints.cpp
)
target_link_libraries(m23_geometry PUBLIC m23_tensor)
target_link_libraries(m23_geometry PRIVATE nlohmann_json::nlohmann_json)  # cameras JSON
add_library(m23::geometry ALIAS m23_geometry)
