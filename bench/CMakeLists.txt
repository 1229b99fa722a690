# One benchmark program per stage; each prints a table. Results: bench/RESULTS.md.

# Renderer throughput against bare ray casting (Open3D's, and Embree's single-ray path).
find_package(embree 3 CONFIG REQUIRED)
add_executable(bench_render render.cpp)
target_link_libraries(bench_render PRIVATE
  elevate3d_options elevate3d_render elevate3d_io embree Open3D::Open3D OpenMP::OpenMP_CXX)
target_compile_definitions(bench_render PRIVATE E3D_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

# Regularized bilateral normal integration on rendered normal maps (geometry/bini.hpp).
add_executable(bench_bini bini.cpp)
target_link_libraries(bench_bini PRIVATE
  elevate3d_options elevate3d_geometry elevate3d_render elevate3d_io OpenMP::OpenMP_CXX)
target_compile_definitions(bench_bini PRIVATE E3D_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

# The paper's 2D enhancement protocol on photographs (issue 3): SDEdit / NC / HFS with the builtin
# backend. Photos: bench/fetch-skimage-photos.
add_executable(bench_enhance2d enhance2d.cpp)
target_link_libraries(bench_enhance2d PRIVATE
  elevate3d_options elevate3d_backends elevate3d_eval elevate3d_core opencv_core opencv_imgproc)

# Fusion by screened Poisson (geometry/fusion.hpp): remove, clean, sample 1M points, depth 9.
add_executable(bench_fusion fusion.cpp)
target_link_libraries(bench_fusion PRIVATE
  elevate3d_options elevate3d_geometry elevate3d_render elevate3d_io OpenMP::OpenMP_CXX)
target_compile_definitions(bench_fusion PRIVATE E3D_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

# Fusion by residual displacement (geometry/displacement.hpp): a degraded spot asked for the
# original's normals, per view of the main schedule, seconds per sub-stage.
add_executable(bench_displacement displacement.cpp)
target_link_libraries(bench_displacement PRIVATE
  elevate3d_options elevate3d_geometry elevate3d_render elevate3d_eval elevate3d_io OpenMP::OpenMP_CXX)
target_compile_definitions(bench_displacement PRIVATE E3D_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

# UV atlas (texture/atlas.hpp): charts, LSCM, packing on 100k and 1M faces.
add_executable(bench_atlas atlas.cpp)
target_link_libraries(bench_atlas PRIVATE
  elevate3d_options elevate3d_texture elevate3d_io OpenMP::OpenMP_CXX)
target_compile_definitions(bench_atlas PRIVATE E3D_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

# The refinement loop per stage and view (pipeline/refine.hpp) on the example.
add_executable(bench_refine refine.cpp)
target_link_libraries(bench_refine PRIVATE elevate3d_options elevate3d_pipeline elevate3d_io)
target_compile_definitions(bench_refine PRIVATE E3D_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

# Open Inference Protocol round trips over loopback (issue 8): a flux_velocity-sized call in JSON
# and binary, and the protocol's share of a built-in sampler run.
add_executable(bench_remote remote.cpp)
target_link_libraries(bench_remote PRIVATE
  elevate3d_options elevate3d_serve elevate3d_backends PkgConfig::HTTPLIB Threads::Threads)

# Textured tori of 1M and 5M faces for timing `elevate3d unwrap` against other atlas tools
# (issue 18; the timings are of the command itself, see bench/RESULTS.md "unwrap").
add_executable(bench_unwrap_meshes unwrap_meshes.cpp)
target_link_libraries(bench_unwrap_meshes PRIVATE elevate3d_options elevate3d_io elevate3d_core)

# `elevate3d serve` under load (issue 19): 1, 4 and 16 concurrent clients over loopback, latency
# percentiles, throughput and the 503s the clients retried.
add_executable(bench_serve_load serve_load.cpp)
target_link_libraries(bench_serve_load PRIVATE
  elevate3d_options elevate3d_serve elevate3d_remote Threads::Threads)

# Eval's Chamfer-L2 of two models against an HQ model, split by direction, material and place
# (eval/geometry_metrics.hpp): where a refinement's Chamfer change comes from.
add_executable(bench_chamfer_parts chamfer_parts.cpp)
target_link_libraries(bench_chamfer_parts PRIVATE
  elevate3d_options elevate3d_eval elevate3d_io elevate3d_core Open3D::Open3D)
