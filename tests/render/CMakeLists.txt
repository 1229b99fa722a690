# tests for src/render: see tests/CMakeLists.txt for e3d_add_test
