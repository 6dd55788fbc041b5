# m23_nn: Module and layers, fused attention, decoder layers, optimizers, checkpoints
# (../shared/DESIGN.md). Depends on m23_tensor only.
add_library(m23_nn STATIC
  # parameters, modules, layers, optimizers, checkpoints
  init.cpp
  # attention kernels and the layers built on them
)
target_link_libraries(m23_nn PUBLIC m23_tensor)
add_library(m23::nn ALIAS m23_nn)
