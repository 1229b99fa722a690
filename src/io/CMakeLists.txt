add_library(elevate3d_io STATIC
  mesh_io.cpp
  gltf_read.cpp
  gltf_accessors.cpp
  gltf_scene.cpp
  model_folder.cpp
  gltf_write.cpp
  obj_io.cpp
  ply_read.cpp
  ply_write.cpp
)
target_link_libraries(elevate3d_io
  PUBLIC elevate3d_core
  PRIVATE TinyGLTF::TinyGLTF tinyobjloader::tinyobjloader
          opencv_core opencv_imgproc opencv_imgcodecs spdlog::spdlog nlohmann_json::nlohmann_json)
