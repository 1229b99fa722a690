# Projection mapping, UV atlas, bake and export (DESIGN.md section 7).
add_library(elevate3d_texture STATIC
  projection_texture.cpp
  atlas.cpp
  atlas_charts.cpp
  atlas_segment.cpp
  atlas_lscm.cpp
  pack.cpp
  pack_free_space.cpp
  bake.cpp
  bake_raster.cpp
  bake_fill.cpp
  export.cpp
  mesh_color.cpp
  unwrap.cpp
)
target_link_libraries(elevate3d_texture
  PUBLIC elevate3d_core elevate3d_render
  PRIVATE elevate3d_geometry opencv_core opencv_imgproc OpenMP::OpenMP_CXX
          spdlog::spdlog Open3D::Open3D)
