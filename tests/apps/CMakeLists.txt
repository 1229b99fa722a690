# tests for src/apps: see tests/CMakeLists.txt for e3d_add_test
