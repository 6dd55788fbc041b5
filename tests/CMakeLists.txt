# One doctest executable per area, each registered with CTest. Tests that need ../shared/data
# find it through M23_SHARED_DATA (set here) and report "skipped" when it is absent.
set(M23_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "The team's shared folder (data, peer); optional")

# The helpers every test shares (namespace m23::testing, tests/*.h) and doctest's main: they need
# only m23_tensor, so that each test links just the libraries it tests.
add_library(m23_test_main STATIC test_main.cpp gradcheck.cpp check_close.cpp fixture.cpp test_util.cpp cli.cpp)
target_link_libraries(m23_test_main PUBLIC m23_tensor doctest::doctest)
target_compile_definitions(m23_test_main PUBLIC
  M23_FIXTURES_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
  M23_SHARED_DIR="${M23_SHARED_DIR}"
  M23_NPM_DIR="${PROJECT_SOURCE_DIR}/third_party/npm")

# The op table (op_cases.h), without doctest: test_ops_table checks it, benchmarks/bench_ops times it.
add_library(m23_op_cases STATIC op_cases.cpp)
target_link_libraries(m23_op_cases PUBLIC m23_tensor m23_options)

# m23_add_test(NAME LIBRARY... SOURCE...): one executable, registered with CTest, linked with the
# libraries it tests (the m23_* arguments; each brings the libraries below it) and the helpers.
function(m23_add_test name)
  set(libs "")
  set(sources "")
  foreach(arg ${ARGN})
    if(arg MATCHES "^m23_")
      list(APPEND libs ${arg})
    else()
      list(APPEND sources ${arg})
    endif()
  endforeach()
  add_executable(${name} ${sources})
  target_link_libraries(${name} PRIVATE ${libs} m23_test_main m23_options)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES TIMEOUT 600)
endfunction()

# The table: test, the library (or libraries) it tests, its sources. One line per area, by layer
# (scripts/layering.cmake: tensor, text, nn, geometry, data, render, diffusion, eval, pipeline).
#            test                        library              sources
m23_add_test(test_grad                   m23_tensor           test_grad.cpp)
m23_add_test(test_dist                   m23_dist             test_dist.cpp)
m23_add_test(test_ops_table              m23_op_cases         test_ops_table.cpp)
m23_add_test(test_tensor                 m23_tensor           test_tensor.cpp)
m23_add_test(test_torch_parity           m23_tensor           test_torch_parity.cpp)
m23_add_test(test_io                     m23_tensor           test_io.cpp test_io_safetensors.cpp test_io_torch.cpp)
m23_add_test(test_vmath                  m23_tensor           test_vmath.cpp)
m23_add_test(test_gemm                   m23_tensor           test_gemm.cpp)
m23_add_test(test_text                   m23_text             test_text.cpp test_clip_tokenizer.cpp)
m23_add_test(test_decoder_layers         m23_nn               test_decoder_layers.cpp)
m23_add_test(test_attention              m23_nn               test_attention.cpp)
# The dispatch forced to the AVX2 kernel (M23_ISA=avx2; every machine m23 runs on has AVX2 + FMA): on an AVX-512
# machine this is the path an AVX2-only user's GEMM takes. test_attention too: its ops sit on GEMM.
# test_denoiser too: the whole model against PyTorch's on the AVX2 GEMM.
add_test(NAME test_gemm_forced_avx2 COMMAND test_gemm)
add_test(NAME test_attention_forced_avx2 COMMAND test_attention)
add_test(NAME test_denoiser_forced_avx2 COMMAND test_denoiser)
set_tests_properties(test_gemm_forced_avx2 test_attention_forced_avx2 test_denoiser_forced_avx2 PROPERTIES
                     ENVIRONMENT M23_ISA=avx2 TIMEOUT 600)
m23_add_test(test_nn_core                m23_nn               test_nn_module.cpp test_nn_layers.cpp test_nn_optim.cpp
                                                              test_nn_checkpoint.cpp test_nn_init.cpp)
m23_add_test(test_nn_recurrent           m23_nn               test_nn_recurrent.cpp)
m23_add_test(test_denoiser               m23_nn               test_denoiser.cpp)
m23_add_test(test_text_encoder           m23_nn               test_text_encoder.cpp test_clip_text.cpp)
m23_add_test(test_geometry_formats       m23_geometry m23_render
                                                              test_geometry_formats_bvh.cpp test_geometry_formats_retarget.cpp
                                                              test_geometry_formats_amc.cpp test_geometry_formats_keypoints.cpp
                                                              test_geometry_formats_render.cpp test_geometry_formats_bvh_smpl.cpp)
m23_add_test(test_geometry_core          m23_geometry         test_geometry_skeleton.cpp test_geometry_humanml3d.cpp)
m23_add_test(test_geometry_skeleton_fit  m23_geometry m23_data test_geometry_skeleton_fit.cpp)
m23_add_test(test_geometry_cameras       m23_geometry         test_geometry_camera.cpp test_geometry_triangulation.cpp
                                                              test_geometry_camera_files.cpp test_geometry_recovery.cpp)
m23_add_test(test_datasets_layout        m23_data             test_datasets_layout.cpp test_datasets_batching.cpp)
m23_add_test(test_datasets_import        m23_data             test_datasets_import.cpp test_datasets_merge.cpp)
m23_add_test(test_datasets_procedural    m23_data             test_datasets_procedural.cpp)
m23_add_test(test_diffusion              m23_diffusion        test_diffusion.cpp)
# eval/: the HumanML3D metrics and the results table.
m23_add_test(test_eval_metrics           m23_eval             test_eval_metrics.cpp test_eval_report.cpp)
m23_add_test(test_eval_physics           m23_eval             test_eval_physics.cpp)
m23_add_test(test_eval_pose              m23_eval m23_data    test_eval_pose.cpp)
m23_add_test(test_pipeline               m23_pipeline         test_pipeline.cpp test_train_step.cpp test_sample.cpp
                                                              test_foot_contact.cpp
                                                              test_trainer.cpp test_export.cpp test_pipeline_train2d.cpp
                                                              test_mdm3d.cpp test_trainer_switches.cpp)
m23_add_test(test_evaluator              m23_pipeline         test_evaluator.cpp test_evaluator_t2m.cpp)
m23_add_test(test_published_model        m23_pipeline         test_published_model.cpp)
# The shipped checkpoint's motions do what their prompts say (a model check, not a code check: left out
# of the sanitizer build, whose sampling paths test_pipeline covers).
if(NOT M23_SANITIZE)
  m23_add_test(test_shipped_model        m23_pipeline         test_shipped_model.cpp)
  target_compile_definitions(test_shipped_model PRIVATE M23_SHIPPED_CHECKPOINT="${M23_SHIPPED_CHECKPOINT}"
                                                        M23_PROCEDURAL_CHECKPOINT="${M23_PROCEDURAL_CHECKPOINT}")
endif()
# The command-line tools as people run them (only when they are built; the asan preset leaves them out),
# through tests/cli.h; each links the libraries whose results it compares with the tool's.
if(TARGET m23-data)
  m23_add_test(test_cli_data             m23_geometry         test_cli_data.cpp test_cli_data_torch.cpp)
  target_compile_definitions(test_cli_data PRIVATE M23_DATA_EXE="$<TARGET_FILE:m23-data>")
  add_dependencies(test_cli_data m23-data)
endif()
if(TARGET m23-train)
  m23_add_test(test_cli_train            m23_pipeline         test_cli_train.cpp test_cli_train_clip.cpp)
  target_compile_definitions(test_cli_train PRIVATE M23_TRAIN_EXE="$<TARGET_FILE:m23-train>"
                                                    M23_SAMPLE_EXE="$<TARGET_FILE:m23-sample>")
  add_dependencies(test_cli_train m23-train m23-sample)
  find_package(GIF 5 REQUIRED)  # it decodes m23-sample's preview GIF itself
  target_link_libraries(test_cli_train PRIVATE GIF::GIF)
  if(NOT M23_SANITIZE)  # samples the shipped model (as test_shipped_model, left out of the sanitizer build)
    m23_add_test(test_cli_sample_outputs m23_eval m23_geometry test_cli_sample_outputs.cpp)
    target_compile_definitions(test_cli_sample_outputs PRIVATE M23_SAMPLE_EXE="$<TARGET_FILE:m23-sample>")
    add_dependencies(test_cli_sample_outputs m23-sample)
  endif()
endif()
# Data-parallel m23-train under mpirun (when the build has MPI): 2 and 3 ranks on loopback.
if(TARGET m23-train AND M23_HAVE_MPI AND NOT M23_SANITIZE)
  m23_add_test(test_cli_mpi              m23_pipeline         test_cli_mpi.cpp)
  target_compile_definitions(test_cli_mpi PRIVATE M23_TRAIN_EXE="$<TARGET_FILE:m23-train>"
                                                  M23_SAMPLE_EXE="$<TARGET_FILE:m23-sample>"
                                                  M23_EVAL_EXE="$<TARGET_FILE:m23-eval>"
                                                  M23_PROCEDURAL_CHECKPOINT="${M23_PROCEDURAL_CHECKPOINT}"
                                                  M23_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  add_dependencies(test_cli_mpi m23-train m23-sample m23-eval)
endif()
if(TARGET m23-eval)
  m23_add_test(test_cli_eval             m23_pipeline         test_cli_eval.cpp)
  target_compile_definitions(test_cli_eval PRIVATE M23_TRAIN_EXE="$<TARGET_FILE:m23-train>"
                                                   M23_EVAL_EXE="$<TARGET_FILE:m23-eval>"
                                                   M23_SAMPLE_EXE="$<TARGET_FILE:m23-sample>")
  add_dependencies(test_cli_eval m23-train m23-eval m23-sample)
endif()
if(TARGET m23-bench)
  m23_add_test(test_cli_bench            m23_tensor           test_cli_bench.cpp)
  target_compile_definitions(test_cli_bench PRIVATE M23_BENCH_EXE="$<TARGET_FILE:m23-bench>")
  add_dependencies(test_cli_bench m23-bench)
endif()
# Blender's BVH importer on an m23-sample BVH: its joints equal the .npy within 1 cm (passes with
# "skipped" when blender is not installed; tests/blender/check_sample_in_blender.sh).
if(TARGET m23-sample AND NOT M23_SANITIZE)
  add_test(NAME blender_sample_bvh
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/blender/check_sample_in_blender.sh $<TARGET_FILE:m23-sample>)
  set_tests_properties(blender_sample_bvh PROPERTIES TIMEOUT 600)
endif()
# Kill -9 soak of m23-train (issue 18): 3 SIGKILLs at random moments in CI, each resumed; the end equals
# an uninterrupted run, log.csv has every step once, no temporary file is left (tests/soak_kill.sh; the
# full soak is 20 kills: tests/soak_kill.sh build/release/apps/m23-train 20 400).
if(TARGET m23-train AND TARGET m23-data AND NOT M23_SANITIZE)
  add_test(NAME soak_kill COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/soak_kill.sh $<TARGET_FILE:m23-train> 3 150)
  set_tests_properties(soak_kill PROPERTIES TIMEOUT 600)
endif()
# docs/bad-input.md is what the CLI tests see (scripts/bad_input_table.sh): regenerated and compared.
if(TARGET test_cli_data AND TARGET test_cli_train AND NOT M23_SANITIZE)
  add_test(NAME bad_input_table_current
           COMMAND bash -c "'${PROJECT_SOURCE_DIR}/scripts/bad_input_table.sh' '${PROJECT_BINARY_DIR}' \"$0\" >/dev/null && diff -u '${PROJECT_SOURCE_DIR}/docs/bad-input.md' \"$0\"" ${CMAKE_CURRENT_BINARY_DIR}/bad-input.md)
  set_tests_properties(bad_input_table_current PROPERTIES TIMEOUT 600)
endif()
# The layering (scripts/layering.cmake holds the table): every #include between libraries downward; and
# the check itself refuses an upward include (a fixture tree with tensor/ including nn/).
add_test(NAME layering COMMAND ${CMAKE_COMMAND} -DROOT=${PROJECT_SOURCE_DIR} -P
                               ${PROJECT_SOURCE_DIR}/scripts/layering.cmake)
add_test(NAME layering_refuses_upward
         COMMAND ${CMAKE_COMMAND} -DROOT=${CMAKE_CURRENT_SOURCE_DIR}/fixtures/layering_upward -P
                 ${PROJECT_SOURCE_DIR}/scripts/layering.cmake)
set_tests_properties(layering_refuses_upward PROPERTIES PASS_REGULAR_EXPRESSION
                     "tensor/upward.h: #include \"nn/module.h\": tensor may not use nn")
# Inside nn the rooms are layered too (kernels < modules < models): a fixture tree with nn/kernels
# including nn/modules, refused, beside downward includes between the rooms, accepted.
add_test(NAME layering_refuses_upward_room
         COMMAND ${CMAKE_COMMAND} -DROOT=${CMAKE_CURRENT_SOURCE_DIR}/fixtures/layering_rooms -P
                 ${PROJECT_SOURCE_DIR}/scripts/layering.cmake)
set_tests_properties(
  layering_refuses_upward_room PROPERTIES
  PASS_REGULAR_EXPRESSION
  "nn/kernels/upward.h: #include \"nn/modules/module.h\":[ \n]+nn/kernels[ \n]+may[ \n]+not[ \n]+use[ \n]+nn/modules"
  FAIL_REGULAR_EXPRESSION "downward\\.(h|cpp):")
