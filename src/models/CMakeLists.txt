add_library(elevate3d_models STATIC
  latent.cpp
  patch_prior.cpp
  pixel_codec.cpp
  luminance_relief.cpp
)
target_link_libraries(elevate3d_models
  PUBLIC elevate3d_core
  PRIVATE opencv_core opencv_imgproc Eigen3::Eigen OpenMP::OpenMP_CXX)

# The backend registry sits above both models and the sampler (its Backend carries the sampler
# defaults that suit each backend), so it is its own library.
add_library(elevate3d_backends STATIC registry.cpp)
target_link_libraries(elevate3d_backends PUBLIC elevate3d_models elevate3d_diffusion)
