# One benchmark program per stage; each prints a table. Results: bench/RESULTS.md.

# Renderer throughput against bare ray casting (Open3D's, and Embree's single-ray path).
find_package(embree 3 CONFIG REQUIRED)
add_executable(bench_render render.cpp)
target_link_libraries(bench_render PRIVATE
  elevate3d_options elevate3d_render elevate3d_io embree Open3D::Open3D OpenMP::OpenMP_CXX)
target_compile_definitions(bench_render PRIVATE E3D_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
