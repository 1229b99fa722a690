# tests for src/eval: see tests/CMakeLists.txt for e3d_add_test
