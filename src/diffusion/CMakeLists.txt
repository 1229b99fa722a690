find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3f)

add_library(elevate3d_diffusion STATIC
  frequency_filter.cpp
  sampler.cpp
  schedule.cpp
)
target_link_libraries(elevate3d_diffusion
  PUBLIC elevate3d_models
  PRIVATE PkgConfig::FFTW3 opencv_core opencv_imgproc)
