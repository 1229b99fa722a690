add_library(elevate3d_geometry STATIC
  simplify.cpp
  uv_refit.cpp
)
# Open3D: closest points on the simplified mesh for the UV refit (RaycastingScene).
target_link_libraries(elevate3d_geometry
  PUBLIC elevate3d_core
  PRIVATE meshoptimizer::meshoptimizer spdlog::spdlog Open3D::Open3D)
# Normal-map processing and unprojection of the geometry refinement (DESIGN.md section 6):
# OpenCV for the FFT of the L0 smoother and the distance transform of its background fill.
target_sources(elevate3d_geometry PRIVATE
  l0_smoothing.cpp
  normal_blend.cpp
  reliability_filter.cpp
  unproject.cpp
)
target_link_libraries(elevate3d_geometry PRIVATE opencv_core opencv_imgproc)
# Regularized bilateral normal integration (DESIGN.md section 6): OpenMP for the matrix-free CG.
target_sources(elevate3d_geometry PRIVATE
  bini.cpp
  bini_multigrid.cpp
  bini_solvers.cpp
  bini_system.cpp
)
target_link_libraries(elevate3d_geometry PRIVATE OpenMP::OpenMP_CXX)
# The energy's and the build's loops pick present neighbours by selects: only without trapping
# math (no program here reads the floating-point exception flags) may the compiler compute both
# sides and vectorize; they read and write a dozen arrays, more than g++'s default of 10 run-time
# overlap tests. Values are unchanged: no reassociation, no contraction. (g++'s spelling; other
# compilers build the same code unvectorized there.)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(bini.cpp bini_system.cpp PROPERTIES COMPILE_OPTIONS
    "-fno-trapping-math;--param=vect-max-version-for-alias-checks=40")
endif()
# Fusion by screened Poisson (DESIGN.md section 6): Open3D's reconstruction, Embree-backed
# face-id rasters through elevate3d_render.
target_sources(elevate3d_geometry PRIVATE
  fusion.cpp
  fusion_cleanup.cpp
)
target_link_libraries(elevate3d_geometry PRIVATE elevate3d_render)
# Fusion by residual displacement (DESIGN.md section 6, the default fusion): change region and
# residual integration, welded topology, adaptive subdivision, the per-view displacement. Its
# headers take G-buffers, hence elevate3d_render in the interface; OpenCV for the distance
# transforms of the change region, OpenMP for the multigrid-preconditioned CG.
target_sources(elevate3d_geometry PRIVATE
  change_region.cpp
  grid_multigrid.cpp
  residual_integration.cpp
  mesh_topology.cpp
  welded_normals.cpp
  subdivision.cpp
  displacement.cpp
)
target_link_libraries(elevate3d_geometry PUBLIC elevate3d_render)
