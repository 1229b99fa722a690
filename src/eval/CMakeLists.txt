add_library(elevate3d_eval STATIC
  degrade.cpp
  image_metrics.cpp
)
target_link_libraries(elevate3d_eval
  PUBLIC elevate3d_core elevate3d_geometry
  PRIVATE opencv_core opencv_imgproc opencv_quality spdlog::spdlog)
