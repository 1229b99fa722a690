e3d_add_test(test_core
  SOURCES camera_test.cpp image_test.cpp mesh_test.cpp union_find_test.cpp weld_test.cpp
  LIBS elevate3d_core opencv_core)
