add_library(elevate3d_views STATIC
  presets.cpp
)
target_link_libraries(elevate3d_views PUBLIC elevate3d_core)
