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

# cpp-httplib: Debian ships it compiled (libcpp-httplib.so, built with OpenSSL, zlib and brotli
# support), not header-only; its pkg-config file carries the matching CPPHTTPLIB_* definitions,
# which must be used, since they change the library's class layouts. GLOBAL: the tests use it too.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

# The Open Inference Protocol client backend (issue 8): protocol, tensor contract, HTTP client and
# the remote codec / velocity / normals. Below the backends (src/backends/), which wrap it.
add_library(elevate3d_remote STATIC
  remote/protocol.cpp
  remote/contract.cpp
  remote/client.cpp
  remote/remote_backend.cpp
)
target_link_libraries(elevate3d_remote
  PUBLIC elevate3d_models
  PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)

# `elevate3d serve`: the protocol server of the built-in models (models/builtin_prior.hpp builds
# its prior as the builtin backend does).
add_library(elevate3d_serve STATIC remote/server.cpp remote/server_http.cpp remote/admission.cpp)
target_link_libraries(elevate3d_serve
  PUBLIC elevate3d_models elevate3d_remote
  PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json Threads::Threads)
