# tests for src/io: see tests/CMakeLists.txt for e3d_add_test
