add_library(m23_tensor STATIC
  shape.cpp
  memory.cpp
  tensor.cpp
  autograd.cpp
  threads.cpp
  cpu.cpp
  rng.cpp
  iter.cpp
  ops_elementwise.cpp
  ops_reduce.cpp
  ops_matmul.cpp
  ops_nn.cpp
  ops_shape.cpp
  io_common.cpp
  io_npy.cpp
  io_safetensors.cpp
  io_pickle.cpp
  io_torch.cpp)
add_subdirectory(kernels)
target_link_libraries(m23_tensor PUBLIC m23_options OpenMP::OpenMP_CXX fmt::fmt Eigen3::Eigen
                                 PRIVATE nlohmann_json::nlohmann_json PkgConfig::LIBZIP)
if(M23_SANITIZE)
  # The cache would hide use-after-free from AddressSanitizer.
  target_compile_definitions(m23_tensor PRIVATE M23_ALLOCATOR_NOCACHE)
endif()
add_library(m23::tensor ALIAS m23_tensor)
