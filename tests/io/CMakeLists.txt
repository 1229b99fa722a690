# tests for src/io: see tests/CMakeLists.txt for e3d_add_test
e3d_add_test(test_io
  SOURCES gltf_test.cpp obj_ply_test.cpp roundtrip_test.cpp confinement_test.cpp
  LIBS elevate3d_io nlohmann_json::nlohmann_json spdlog::spdlog)
target_include_directories(test_io PRIVATE ${PROJECT_SOURCE_DIR}/tests)
# Size lies and bombs, with an allocation probe that replaces operator new (its own program).
e3d_add_test(test_io_limits
  SOURCES limits_test.cpp alloc_probe.cpp
  LIBS elevate3d_io nlohmann_json::nlohmann_json)
target_include_directories(test_io_limits PRIVATE ${PROJECT_SOURCE_DIR}/tests)
