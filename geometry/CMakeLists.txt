# m23_geometry: skeleton, rotations, kinematics, cameras, projection, triangulation, HumanML3D
# features, motion file formats (../shared/DESIGN.md). Needs no autodiff: tensor/ for bulk arrays,
# Eigen for small linear algebra. Each area lists its sources in its own block.
set(M23_GEOMETRY_SOURCES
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
  # formats: BVH, ASF/AMC, 2D keypoint sets, retargeting, rendering
  text_lines.cpp
  bvh.cpp
  bvh_smpl.cpp
  retarget.cpp
  amc.cpp
  keypoints.cpp
  render.cpp
  render_views.cpp
  # datasets (geometry/datasets/): layouts, loaders, batching
  datasets/layout.cpp
  datasets/mirror.cpp
  datasets/batching.cpp
  # datasets: procedural motion generator
  datasets/procedural_body.cpp
  datasets/procedural_gait.cpp
  datasets/procedural_inplace.cpp
  datasets/procedural_jumps.cpp
  datasets/procedural_captions.cpp
  datasets/procedural_driver.cpp
  # datasets: importers (Bandai, ASF/AMC trees, Penn Action, synth2d)
  datasets/import_common.cpp
  datasets/captions_bandai.cpp
  datasets/import_bandai.cpp
  datasets/captions_hdm05.cpp
  datasets/import_amc.cpp
  datasets/import_penn.cpp
  datasets/synth2d.cpp
)
if(M23_GEOMETRY_SOURCES)
  add_library(m23_geometry STATIC ${M23_GEOMETRY_SOURCES})
  target_link_libraries(m23_geometry PUBLIC m23_tensor m23_text)
  target_link_libraries(m23_geometry PRIVATE nlohmann_json::nlohmann_json)  # cameras JSON
else()
  add_library(m23_geometry INTERFACE)
  target_link_libraries(m23_geometry INTERFACE m23_tensor)
endif()
add_library(m23::geometry ALIAS m23_geometry)
# formats: the renderer writes GIF (giflib, Debian libgif-dev) and PNG (libpng-dev).
find_package(GIF 5 REQUIRED)
find_package(PNG REQUIRED)
target_link_libraries(m23_geometry PRIVATE GIF::GIF PNG::PNG)
