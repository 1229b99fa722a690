e3d_add_test(test_projection_texture
  SOURCES projection_texture_test.cpp
  LIBS elevate3d_texture elevate3d_render elevate3d_io)
e3d_add_test(test_atlas
  SOURCES atlas_test.cpp pack_test.cpp
  LIBS elevate3d_texture elevate3d_io)
e3d_add_test(test_bake
  SOURCES bake_test.cpp export_test.cpp
  LIBS elevate3d_texture elevate3d_render elevate3d_io elevate3d_eval)
