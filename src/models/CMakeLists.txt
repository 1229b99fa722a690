add_library(elevate3d_models STATIC
  latent.cpp
  pixel_codec.cpp
)
target_link_libraries(elevate3d_models
  PUBLIC elevate3d_core
  PRIVATE opencv_core opencv_imgproc)
