# Ray casting goes to Embree 3 directly (Debian: libembree-dev): Open3D's RaycastingScene casts
# rays with mask 0, which Debian's Embree (built with EMBREE_RAY_MASK) never lets hit anything.
find_package(embree 3 CONFIG)
if(NOT embree_FOUND)
  message(FATAL_ERROR "elevate3d_render needs Embree 3 headers: apt-get install libembree-dev "
                      "(scripts/install-deps)")
endif()

add_library(elevate3d_render STATIC
  gbuffer.cpp
  gbuffer_scene.cpp
  gbuffer_trace.cpp
  texture_sample.cpp
  depth_control.cpp
)
target_link_libraries(elevate3d_render
  PUBLIC elevate3d_core
  PRIVATE embree OpenMP::OpenMP_CXX)
