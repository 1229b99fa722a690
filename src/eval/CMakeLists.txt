add_library(elevate3d_eval STATIC
  degrade.cpp
  gap_closed.cpp
  image_metrics.cpp
)
target_link_libraries(elevate3d_eval
  PUBLIC elevate3d_core elevate3d_geometry
  PRIVATE opencv_core opencv_imgproc opencv_quality spdlog::spdlog)

# The evaluation protocol of `elevate3d eval` / `benchmark` (issue 7): renders through
# elevate3d_render, views from elevate3d_views, nearest neighbours by Open3D's KDTreeFlann, the
# RAPSD plot drawn with OpenCV, views evaluated in parallel with OpenMP.
target_sources(elevate3d_eval PRIVATE
  evaluate.cpp
  geometry_metrics.cpp
  plot.cpp
)
target_link_libraries(elevate3d_eval
  PUBLIC elevate3d_render elevate3d_views nlohmann_json::nlohmann_json
  PRIVATE Open3D::Open3D OpenMP::OpenMP_CXX)
