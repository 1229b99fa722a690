# tests for src/io: see tests/CMakeLists.txt for e3d_add_test
e3d_add_test(test_io
  SOURCES gltf_test.cpp obj_ply_test.cpp roundtrip_test.cpp
  LIBS elevate3d_io nlohmann_json::nlohmann_json spdlog::spdlog)
target_include_directories(test_io PRIVATE ${PROJECT_SOURCE_DIR}/tests)
