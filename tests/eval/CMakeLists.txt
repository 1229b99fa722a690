e3d_add_test(test_eval
  SOURCES degrade_test.cpp
  LIBS elevate3d_eval)

# On the spot example: needs the OBJ reader and the renderer.
e3d_add_test(test_eval_spot
  SOURCES degrade_spot_test.cpp
  LIBS elevate3d_eval elevate3d_io elevate3d_render)
