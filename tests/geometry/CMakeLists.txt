e3d_add_test(test_geometry
  SOURCES grid_multigrid_test.cpp simplify_test.cpp uv_refit_test.cpp
  LIBS elevate3d_geometry)
e3d_add_test(test_geometry_normals
  SOURCES l0_smoothing_test.cpp normal_blend_test.cpp reliability_filter_test.cpp
  unproject_test.cpp
  LIBS elevate3d_geometry elevate3d_render)
e3d_add_test(test_bini
  SOURCES bini_test.cpp bini_stencil_test.cpp
  LIBS elevate3d_geometry elevate3d_render OpenMP::OpenMP_CXX)
e3d_add_test(test_fusion
  SOURCES fusion_test.cpp
  LIBS elevate3d_geometry elevate3d_render elevate3d_io)
e3d_add_test(test_displacement
  SOURCES residual_integration_test.cpp subdivision_test.cpp displacement_test.cpp
  LIBS elevate3d_geometry elevate3d_render)
