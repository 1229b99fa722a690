add_library(elevate3d_models STATIC
  latent.cpp
  patch_prior.cpp
  pixel_codec.cpp
  luminance_relief.cpp
  builtin_prior.cpp
)
target_link_libraries(elevate3d_models
  PUBLIC elevate3d_core
  PRIVATE opencv_core opencv_imgproc Eigen3::Eigen OpenMP::OpenMP_CXX)

# The remote models (issue 8): the tensor contract that maps our calls onto the FLUX and Marigold
# models' tensors, and the remote codec / velocity / normals over the protocol client
# (src/serving/). Below the backends (src/backends/), which wrap it.
add_library(elevate3d_remote STATIC
  remote/contract.cpp
  remote/remote_backend.cpp
)
target_link_libraries(elevate3d_remote
  PUBLIC elevate3d_models elevate3d_serving
  PRIVATE nlohmann_json::nlohmann_json spdlog::spdlog)

# `elevate3d serve`: the built-in models behind the contract, answering the protocol's requests
# (models/builtin_prior.hpp builds its prior as the builtin backend does); the HTTP side is
# serving/transport.hpp.
add_library(elevate3d_serve STATIC remote/server.cpp)
target_link_libraries(elevate3d_serve
  PUBLIC elevate3d_models elevate3d_remote elevate3d_serving
  PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
