e3d_add_test(test_views SOURCES presets_test.cpp LIBS elevate3d_views)
e3d_add_test(test_planner SOURCES planner_test.cpp LIBS elevate3d_views elevate3d_io)
