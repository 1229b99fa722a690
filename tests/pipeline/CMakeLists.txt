e3d_add_test(test_config
  SOURCES config_test.cpp
  LIBS elevate3d_pipeline)
target_compile_definitions(test_config PRIVATE
  E3D_CONFIGS_DIR="${PROJECT_SOURCE_DIR}/configs"
  E3D_BINARY_DIR="${CMAKE_CURRENT_BINARY_DIR}")
e3d_add_test(test_refine
  SOURCES refine_test.cpp
  LIBS elevate3d_pipeline elevate3d_eval elevate3d_io elevate3d_render)
# The run directory's owner: its layout, its records' round trip, the foreign-run check.
e3d_add_test(test_run_directory
  SOURCES run_directory_test.cpp
  LIBS elevate3d_pipeline)
# Resume equivalence, refusals and disk-full handling of the run directory (issue 6).
e3d_add_test(test_resume
  SOURCES resume_test.cpp
  LIBS elevate3d_pipeline elevate3d_eval elevate3d_io elevate3d_render)
# `elevate3d benchmark` as a library: variants, assets, aggregation, a tiny run and its rerun.
e3d_add_test(test_benchmark
  SOURCES benchmark_test.cpp
  LIBS elevate3d_pipeline elevate3d_eval elevate3d_io)
# What the loop keeps of what the models give (issue 15): identity and reference backends on an
# analytic textured sphere.
e3d_add_test(test_fidelity
  SOURCES fidelity_test.cpp
  LIBS elevate3d_pipeline elevate3d_eval elevate3d_io opencv_core opencv_imgproc)
# The loop with the displacement fusion: UV charts survive, the thread count changes no byte.
e3d_add_test(test_displacement_loop
  SOURCES displacement_loop_test.cpp
  LIBS elevate3d_pipeline elevate3d_eval elevate3d_io)
# `elevate3d batch` as a library (issue 19): manifests, shards and their sources, the input
# fingerprint, in-process shards with skip-done and redo-what-changed, the merge.
e3d_add_test(test_batch
  SOURCES batch_test.cpp
  LIBS elevate3d_pipeline elevate3d_io)
