# The layering of m23's libraries, kept in one place, and its check (ctest `layering`):
#   cmake -DROOT=<source dir> -P scripts/layering.cmake
# reads every #include "DIR/..." in the .h/.cpp files under each library directory and fails, naming
# the file, line and include, when DIR is neither the library itself nor one it may use. Strictly
# downward: a library may use only those listed before it.
#   tensor     fp32 tensors, autodiff, kernels, npy/safetensors I/O
#   dist       data-parallel runs over MPI: the world, collectives, the gradient reducer
#   text       tokenizer and vocabulary
#   nn         modules, fused attention, the denoisers, the T2M evaluator
#   geometry   cameras, projection, triangulation, skeletons, motion formats
#   data       dataset layouts, captions, batching, importers, the procedural generator
#   render     pictures of motion: the 3D panel, the views, GIF/PNG
#   diffusion  schedules and samplers (the model is a callback)
#   eval       the HumanML3D metrics and the physics metrics
#   pipeline   training, sampling, evaluation protocols over all of the above
#   apps / benchmarks / tests: anything below them (benchmarks also the op table, tests/op_cases.h).
#   fuzz       the libFuzzer harnesses of the parsers: the libraries they parse with, not apps.
# It also reads each library's CMakeLists.txt and fails when target_link_libraries(m23_LIB ...) names
# an m23 library that LIB may not use.
# A library may also have rooms, subdirectories that are layered the same way inside it: every .h/.cpp
# of the library sits in one of its rooms, and an #include "LIB/ROOM/..." from room R names R itself
# or a room R may use (M23_ROOM_USES_<lib>_<R>); a relative "../" include is refused there.
#   nn/kernels   fused autograd kernels (attention, view attention, the GRU recurrence)
#   nn/modules   generic modules (Module, layers, Conv1d, GRU, Transformer layers, optimizers, checkpoints)
#   nn/models    the denoisers, the text encoders, the T2M evaluator
set(M23_LAYERS tensor dist text nn geometry data render diffusion eval pipeline)
set(M23_USES_tensor "")
set(M23_USES_dist tensor)
set(M23_USES_text tensor)
set(M23_USES_nn tensor text)
set(M23_USES_geometry tensor)
set(M23_USES_data tensor text geometry)
set(M23_USES_render tensor geometry)
set(M23_USES_diffusion tensor)
set(M23_USES_eval tensor geometry)
set(M23_USES_pipeline tensor dist text nn geometry data diffusion eval)
set(M23_USES_benchmarks tensor dist text nn geometry data render diffusion eval pipeline benchmarks tests)
set(M23_USES_fuzz tensor dist text nn geometry data eval pipeline fuzz)
set(M23_USES_apps tensor dist text nn geometry data render diffusion eval pipeline apps benchmarks)
set(M23_ROOMS_nn kernels modules models)
set(M23_ROOM_USES_nn_kernels "")
set(M23_ROOM_USES_nn_modules kernels)
set(M23_ROOM_USES_nn_models kernels modules)

if(NOT DEFINED ROOT)
  message(FATAL_ERROR "layering: give -DROOT=<source dir>")
endif()
set(known ${M23_LAYERS} apps benchmarks tests fuzz)
set(violations 0)
set(checked 0)

# Reports one violation (the caller's file, line and include are in msg) and counts it.
function(refuse msg)
  message(SEND_ERROR "layering: ${msg}")
  math(EXPR n "${violations} + 1")
  set(violations ${n} PARENT_SCOPE)
endfunction()

# out := the room of lib that path ("<lib>/<room>/...": a file or an include) is in, or "" if none.
function(room_of lib path out)
  set(room "")
  if(path MATCHES "^${lib}/([A-Za-z0-9_]+)/")
    list(FIND M23_ROOMS_${lib} "${CMAKE_MATCH_1}" r)
    if(NOT r EQUAL -1)
      set(room "${CMAKE_MATCH_1}")
    endif()
  endif()
  set(${out} "${room}" PARENT_SCOPE)
endfunction()

foreach(lib ${M23_LAYERS} apps benchmarks fuzz)
  if(NOT IS_DIRECTORY "${ROOT}/${lib}")
    continue()
  endif()
  file(GLOB_RECURSE files "${ROOT}/${lib}/*.h" "${ROOT}/${lib}/*.cpp")
  foreach(f ${files})
    math(EXPR checked "${checked} + 1")
    file(RELATIVE_PATH rel "${ROOT}" "${f}")
    set(room "")
    if(DEFINED M23_ROOMS_${lib})
      room_of(${lib} "${rel}" room)
      if(NOT room)
        refuse("${rel}: not in one of the rooms of ${lib} (${M23_ROOMS_${lib}})")
        continue()
      endif()
    endif()
    file(STRINGS "${f}" lines REGEX "^[ \t]*#[ \t]*include[ \t]*\"")
    foreach(line ${lines})
      string(STRIP "${line}" line)
      string(REGEX MATCH "\"([^\"]*)\"" m "${line}")
      set(inc "${CMAKE_MATCH_1}")
      if(room AND inc MATCHES "^\\.\\./")
        refuse("${rel}: ${line}: a relative include out of ${lib}/${room}: name the full path")
        continue()
      endif()
      if(NOT inc MATCHES "^([A-Za-z0-9_]+)/")
        continue()  # a file beside it ("foo.h"): the same library (and room)
      endif()
      set(dir "${CMAKE_MATCH_1}")
      list(FIND known "${dir}" k)
      if(k EQUAL -1)
        continue()  # not one of ours (a third-party path)
      endif()
      if(dir STREQUAL lib)
        if(room)  # the room included: this one or one it may use
          room_of(${lib} "${inc}" to)
          list(FIND M23_ROOM_USES_${lib}_${room} "${to}" allowed)
          if(NOT to)
            refuse("${rel}: ${line}: not in one of the rooms of ${lib} (${M23_ROOMS_${lib}})")
          elseif(NOT to STREQUAL room AND allowed EQUAL -1)
            set(uses "${M23_ROOM_USES_${lib}_${room}}")
            refuse("${rel}: ${line}: ${lib}/${room} may not use ${lib}/${to} (it may use: ${uses})")
          endif()
        endif()
        continue()
      endif()
      list(FIND M23_USES_${lib} "${dir}" allowed)
      if(allowed EQUAL -1)
        refuse("${rel}: ${line}: ${lib} may not use ${dir} (it may use: ${M23_USES_${lib}})")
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
  message(FATAL_ERROR "layering: ${violations} include(s), link(s) or file(s) against the layering in "
                      "${checked} files")
endif()
if(checked EQUAL 0)
  message(FATAL_ERROR "layering: no sources under ${ROOT}")
endif()
message(STATUS "layering: ${checked} files, every include downward (between libraries and rooms)")
