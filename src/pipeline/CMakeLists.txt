# The refinement loop (DESIGN.md sections 1, 4 and 9): run configuration so far.
find_package(yaml-cpp REQUIRED)
add_library(elevate3d_pipeline STATIC
  config.cpp
  config_keys.cpp
)
target_link_libraries(elevate3d_pipeline
  PUBLIC elevate3d_core
  PRIVATE yaml-cpp)
# The loop itself: every stage library below it.
target_sources(elevate3d_pipeline PRIVATE refine.cpp refine_geometry.cpp)
target_link_libraries(elevate3d_pipeline
  PUBLIC elevate3d_texture elevate3d_views
  PRIVATE elevate3d_geometry elevate3d_backends elevate3d_io elevate3d_render
          nlohmann_json::nlohmann_json spdlog::spdlog opencv_core opencv_imgproc OpenMP::OpenMP_CXX)
# `elevate3d benchmark` (issue 7): degrade, refine with variants, evaluate, aggregate.
target_sources(elevate3d_pipeline PRIVATE benchmark.cpp benchmark_assets.cpp benchmark_tables.cpp)
target_link_libraries(elevate3d_pipeline PUBLIC elevate3d_eval)
target_sources(elevate3d_pipeline PRIVATE run_state.cpp run_directory.cpp)
# `elevate3d batch` (issue 19): manifests, shards, completion records, child processes, merge;
# the benchmark above runs through it.
target_sources(elevate3d_pipeline PRIVATE
  batch.cpp batch_manifest.cpp batch_object.cpp batch_records.cpp child_process.cpp)
