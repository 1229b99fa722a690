# The refinement loop (DESIGN.md sections 1, 4 and 9): run configuration so far.
find_package(yaml-cpp REQUIRED)
add_library(elevate3d_pipeline STATIC
  config.cpp
)
target_link_libraries(elevate3d_pipeline
  PUBLIC elevate3d_core
  PRIVATE yaml-cpp)
