# The layering of m23's libraries, kept in one place, and its check (ctest `layering`):
#   cmake -DROOT=<source dir> -P scripts/layering.cmake
# reads every #include "DIR/..." in the .h/.cpp files under each library directory and fails, naming
# the file, line and include, when DIR is neither the library itself nor one it may use. Strictly
# downward: a library may use only those listed before it.
#   tensor     fp32 tensors, autodiff, kernels, npy/safetensors I/O
#   text       tokenizer and vocabulary
#   nn         modules, fused attention, the denoisers, the T2M evaluator
#   geometry   cameras, projection, triangulation, skeletons, motion formats
#   data       dataset layouts, captions, batching, importers, the procedural generator
#   render     pictures of motion: the 3D panel, the views, GIF/PNG
#   diffusion  schedules and samplers (the model is a callback)
#   eval       the HumanML3D metrics and the physics metrics
#   pipeline   training, sampling, evaluation protocols over all of the above
#   apps / benchmarks / tests: anything below them (benchmarks also the op table, tests/op_cases.h).
# It also reads each library's CMakeLists.txt and fails when target_link_libraries(m23_LIB ...) names
# an m23 library that LIB may not use.
set(M23_LAYERS tensor text nn geometry data render diffusion eval pipeline)
set(M23_USES_tensor "")
set(M23_USES_text tensor)
set(M23_USES_nn tensor text)
set(M23_USES_geometry tensor)
set(M23_USES_data tensor text geometry)
set(M23_USES_render tensor geometry)
set(M23_USES_diffusion tensor)
set(M23_USES_eval tensor geometry)
set(M23_USES_pipeline tensor text nn geometry data diffusion eval)
set(M23_USES_benchmarks tensor text nn geometry data render diffusion eval pipeline benchmarks tests)
set(M23_USES_apps tensor text nn geometry data render diffusion eval pipeline apps benchmarks)

if(NOT DEFINED ROOT)
  message(FATAL_ERROR "layering: give -DROOT=<source dir>")
endif()
set(known ${M23_LAYERS} apps benchmarks tests)
set(violations 0)
set(checked 0)
foreach(lib ${M23_LAYERS} apps benchmarks)
  if(NOT IS_DIRECTORY "${ROOT}/${lib}")
    continue()
  endif()
  file(GLOB_RECURSE files "${ROOT}/${lib}/*.h" "${ROOT}/${lib}/*.cpp")
  foreach(f ${files})
    math(EXPR checked "${checked} + 1")
    file(STRINGS "${f}" lines REGEX "^[ \t]*#[ \t]*include[ \t]*\"")
    foreach(line ${lines})
      string(REGEX MATCH "\"([A-Za-z0-9_]+)/" m "${line}")
      if(NOT m)
        continue()  # a file beside it ("foo.h"): the same library
      endif()
      set(dir "${CMAKE_MATCH_1}")
      list(FIND known "${dir}" k)
      if(k EQUAL -1)
        continue()  # not one of ours (a third-party path)
      endif()
      if(dir STREQUAL lib)
        continue()
      endif()
      list(FIND M23_USES_${lib} "${dir}" allowed)
      if(allowed EQUAL -1)
        file(RELATIVE_PATH rel "${ROOT}" "${f}")
        string(STRIP "${line}" line)
        message(SEND_ERROR "layering: ${rel}: ${line}: ${lib} may not use ${dir} (it may use: ${M23_USES_${lib}})")
        math(EXPR violations "${violations} + 1")
      endif()
    endforeach()
  endforeach()
endforeach()
# The build follows the same table: a library's CMakeLists links only m23 libraries it may use.
foreach(lib ${M23_LAYERS})
  if(NOT EXISTS "${ROOT}/${lib}/CMakeLists.txt")
    continue()
  endif()
  file(READ "${ROOT}/${lib}/CMakeLists.txt" cmake_text)
  string(REGEX MATCHALL "target_link_libraries\\(m23_${lib}[^)]*\\)" links "${cmake_text}")
  foreach(link ${links})
    string(REGEX MATCHALL "m23_[a-z0-9]+" used "${link}")
    foreach(u ${used})
      string(REGEX REPLACE "^m23_" "" dep "${u}")
      if(dep STREQUAL lib OR dep STREQUAL "options")
        continue()
      endif()
      list(FIND M23_USES_${lib} "${dep}" allowed)
      if(allowed EQUAL -1)
        message(SEND_ERROR "layering: ${lib}/CMakeLists.txt links ${u}: ${lib} may not use ${dep} (it may use: ${M23_USES_${lib}})")
        math(EXPR violations "${violations} + 1")
      endif()
    endforeach()
  endforeach()
endforeach()
if(violations GREATER 0)
  message(FATAL_ERROR "layering: ${violations} include(s) or link(s) against the layering in ${checked} files")
endif()
if(checked EQUAL 0)
  message(FATAL_ERROR "layering: no sources under ${ROOT}")
endif()
message(STATUS "layering: ${checked} files, every include downward")
