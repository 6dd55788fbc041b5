# m23_eval: the HumanML3D evaluation metrics of Guo et al. 2022 (SPEC §8) on evaluator embeddings,
# the physics metrics of joint motions (skating, penetration, floating, jerk, bone lengths),
# and the results table (JSON, Markdown). Uses tensor/ and geometry/ (the mirror-image measure).
add_library(m23_eval STATIC
  metrics.cpp
  report.cpp
  physics.cpp
  pose_tests.cpp
)
target_link_libraries(m23_eval PUBLIC m23_geometry m23_tensor Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json)
add_library(m23::eval ALIAS m23_eval)
