add_library(elevate3d_render STATIC
  gbuffer.cpp
  texture_sample.cpp
)
target_link_libraries(elevate3d_render
  PUBLIC elevate3d_core
  PRIVATE Open3D::Open3D OpenMP::OpenMP_CXX spdlog::spdlog)
