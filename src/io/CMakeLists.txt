add_library(elevate3d_io STATIC
  mesh_io.cpp
)
target_link_libraries(elevate3d_io
  PUBLIC elevate3d_core
  PRIVATE TinyGLTF::TinyGLTF tinyobjloader::tinyobjloader Open3D::Open3D
          opencv_core opencv_imgproc opencv_imgcodecs spdlog::spdlog nlohmann_json::nlohmann_json)
