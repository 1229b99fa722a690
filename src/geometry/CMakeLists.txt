add_library(elevate3d_geometry STATIC
  simplify.cpp
  uv_refit.cpp
)
# Open3D: closest points on the simplified mesh for the UV refit (RaycastingScene).
target_link_libraries(elevate3d_geometry
  PUBLIC elevate3d_core
  PRIVATE meshoptimizer::meshoptimizer spdlog::spdlog Open3D::Open3D)
