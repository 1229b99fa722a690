add_executable(elevate3d
  main.cpp
)
target_link_libraries(elevate3d PRIVATE elevate3d_io elevate3d_render elevate3d_eval CLI11::CLI11 spdlog::spdlog)
