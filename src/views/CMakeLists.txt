add_library(elevate3d_views STATIC
  presets.cpp
)
target_link_libraries(elevate3d_views PUBLIC elevate3d_core)
# View planning (DESIGN.md section 4): candidates rendered through elevate3d_render, mask
# morphology by OpenCV, candidates scored in parallel with OpenMP.
target_sources(elevate3d_views PRIVATE
  planner.cpp
  planner_checks.cpp
  planner_maps.cpp
)
target_link_libraries(elevate3d_views
  PUBLIC elevate3d_render
  PRIVATE opencv_core opencv_imgproc OpenMP::OpenMP_CXX)
