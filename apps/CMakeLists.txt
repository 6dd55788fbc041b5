# Command-line tools. Each catches m23::Error, prints one clear line and exits non-zero.

# m23-bench: one JSON line per case, in the format of ../shared/peer/torch_m23.py. The case files
# register themselves with static registrars, so they are compiled into the executable itself
# (a static library would drop them); a new area adds its bench/cases_*.cpp here.
add_executable(m23-bench
  m23_bench.cpp
  bench/bench.cpp
  bench/cases_gemm.cpp
  bench/cases_fma.cpp
  bench/cases_mlp.cpp
  bench/cases_attn.cpp
  bench/cases_sample.cpp
  bench/cases_layer.cpp
  bench/cases_geometry.cpp
  bench/cases_model.cpp
  bench/forward.cpp
  ${PROJECT_SOURCE_DIR}/benchmarks/fma_peak.cpp)
target_link_libraries(m23-bench PRIVATE m23_pipeline m23_tensor m23_nn m23_diffusion m23_geometry m23_options CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)

# m23-data: motion data tools; one file per subcommand (apps/data/command.h), listed here.
add_executable(m23-data
  m23_data.cpp
  # subcommands: apps/data/cmd_*.cpp
  data/cmd_bvh.cpp
  data/cmd_amc.cpp
  data/cmd_convert.cpp
  data/cmd_clip_tokenize.cpp
  data/cmd_render.cpp
  data/cmd_project.cpp
  data/cmd_triangulate.cpp
  data/cmd_features.cpp
  data/cmd_recover.cpp
  # datasets: layouts (stats, checks)
  data/cmd_stats.cpp
  # datasets: procedural
  data/cmd_procedural.cpp
  # datasets: importers
  data/cmd_import.cpp
  data/cmd_synth2d.cpp
  data/cmd_merge2d.cpp
)
target_link_libraries(m23-data PRIVATE m23_data m23_text m23_render m23_geometry m23_tensor m23_options CLI11::CLI11 nlohmann_json::nlohmann_json
                                       fmt::fmt)

# m23-train: the Motion-2-to-3 trainer (pipeline/trainer.h) on a HumanML3D-layout dataset.
add_executable(m23-train m23_train.cpp train/loss_plot.cpp train/run.cpp train/evaluator_run.cpp)
target_link_libraries(m23-train PRIVATE m23_dist m23_pipeline m23_data m23_render m23_geometry m23_options CLI11::CLI11 fmt::fmt)

# m23-sample: text -> 3D motion with a trained checkpoint (pipeline/sample.h).
add_executable(m23-sample m23_sample.cpp)
target_link_libraries(m23-sample PRIVATE m23_dist m23_pipeline m23_render m23_geometry m23_options CLI11::CLI11 nlohmann_json::nlohmann_json
                                         fmt::fmt)
# Its default --checkpoint: the small model shipped in models/ (models/README.md says how it was trained).
target_compile_definitions(m23-sample PRIVATE M23_SHIPPED_CHECKPOINT="${M23_SHIPPED_CHECKPOINT}")

# m23-eval: the HumanML3D metrics of a model or the real motions (pipeline/evaluation.h), results as JSON and Markdown.
add_executable(m23-eval m23_eval.cpp eval/motion_checks.cpp)
target_link_libraries(m23-eval PRIVATE m23_dist m23_pipeline m23_eval m23_geometry m23_options CLI11::CLI11 nlohmann_json::nlohmann_json
                                       fmt::fmt)
