add_library(elevate3d_core STATIC
  atomic_write.cpp
  camera.cpp
  camera_json.cpp
  contact_sheet.cpp
  image.cpp
  image_header.cpp
  image_io.cpp
  image_ops.cpp
  mesh.cpp
  mesh_check.cpp
  mesh_stats.cpp
  weld.cpp
  primitives.cpp
  transform.cpp
)
target_link_libraries(elevate3d_core
  PUBLIC elevate3d_options Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE opencv_core opencv_imgproc opencv_imgcodecs spdlog::spdlog)
