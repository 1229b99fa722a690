e3d_add_test(test_render
  SOURCES gbuffer_test.cpp texture_sample_test.cpp
  LIBS elevate3d_render)
