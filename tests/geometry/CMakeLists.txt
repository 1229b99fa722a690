# tests for src/geometry: see tests/CMakeLists.txt for e3d_add_test
