add_executable(elevate3d
  main.cpp
  degrade.cpp
  enhance.cpp
  info.cpp
  integrate.cpp
  refine.cpp
  render.cpp
  eval.cpp
  benchmark.cpp
  batch.cpp
  serve.cpp
  doctor.cpp
  report.cpp
  unwrap.cpp
  progress.cpp
)
target_include_directories(elevate3d PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(elevate3d PRIVATE
  elevate3d_options elevate3d_io elevate3d_render elevate3d_eval elevate3d_views elevate3d_backends elevate3d_serve elevate3d_geometry elevate3d_pipeline elevate3d_report elevate3d_texture
  CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)
