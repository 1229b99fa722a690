e3d_add_test(test_geometry
  SOURCES simplify_test.cpp uv_refit_test.cpp
  LIBS elevate3d_geometry)
