# m23_data: the datasets on disk and their loading for training (docs/ARCHITECTURE.md): the two
# layouts (HumanML3D's 3D one, our 2D keypoint one), captions, batching at 30 fps with a prefetch
# pool, the importers (Bandai-Namco, ASF/AMC trees, Penn Action, synth2d) and the procedural motion
# generator. Above geometry (skeletons, formats, cameras) and text (caption tokens).
add_library(m23_data STATIC
  # layouts, loaders, batching
  stager.cpp
  layout.cpp
  mirror.cpp
  batching.cpp
  # procedural motion generator
  procedural_body.cpp
  procedural_gait.cpp
  procedural_inplace.cpp
  procedural_jumps.cpp
  procedural_captions.cpp
  procedural_driver.cpp
  # importers (Bandai, ASF/AMC trees, Penn Action, synth2d)
  import_common.cpp
  captions_bandai.cpp
  import_bandai.cpp
  captions_hdm05.cpp
  import_amc.cpp
  import_penn.cpp
  synth2d.cpp
  merge2d.cpp
)
target_link_libraries(m23_data PUBLIC m23_geometry m23_text m23_tensor)
# meta.json (nlohmann-json); host-side arrays reduced with xtensor (the feature statistics).
target_link_libraries(m23_data PRIVATE nlohmann_json::nlohmann_json xtensor)
add_library(m23::data ALIAS m23_data)
