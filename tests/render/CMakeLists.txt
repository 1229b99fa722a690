e3d_add_test(test_render
  SOURCES gbuffer_test.cpp texture_sample_test.cpp
  LIBS elevate3d_render)

# The renderer on the real assets, read through the IO stage.
e3d_add_test(test_render_assets
  SOURCES assets_render_test.cpp
  LIBS elevate3d_render elevate3d_io elevate3d_views)
