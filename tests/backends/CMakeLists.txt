e3d_add_test(test_backends
  SOURCES registry_test.cpp
  LIBS elevate3d_backends elevate3d_render)
