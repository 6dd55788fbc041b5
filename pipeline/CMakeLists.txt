# m23_pipeline: the Motion-2-to-3 pipeline — where motion data, cameras and the diffusion model's
# tensors meet (../shared/DESIGN.md: diffusion/ must not know about cameras, so this sits above
# diffusion/, geometry/ and nn/).
add_library(m23_pipeline STATIC
  views.cpp
  foot_contact.cpp
  train_step.cpp
  sample.cpp
  stage.cpp
  checkpoint_meta.cpp
  batch_source.cpp
  trained_model.cpp
  published.cpp
  published_stats.cpp
  trainer.cpp
  features3d.cpp
  generate.cpp
  evaluator.cpp
  evaluator_t2m.cpp
  evaluation.cpp
)
target_link_libraries(m23_pipeline PUBLIC m23_diffusion m23_data m23_geometry m23_nn m23_eval)
target_link_libraries(m23_pipeline PRIVATE nlohmann_json::nlohmann_json)  # checkpoint metadata
add_library(m23::pipeline ALIAS m23_pipeline)
