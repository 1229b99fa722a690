add_library(elevate3d_geometry STATIC
  simplify.cpp
)
target_link_libraries(elevate3d_geometry
  PUBLIC elevate3d_core
  PRIVATE meshoptimizer::meshoptimizer spdlog::spdlog)
