# End-to-end tests of the command-line tool: run the real binary, check exit codes and outputs.
e3d_add_test(test_cli SOURCES cli_test.cpp read_options_cli_test.cpp LIBS elevate3d_io elevate3d_core)
target_compile_definitions(test_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_cli elevate3d)
# `elevate3d enhance` end to end, at 32×32 and a few steps.
e3d_add_test(test_enhance_cli SOURCES enhance_cli_test.cpp LIBS elevate3d_core)
target_compile_definitions(test_enhance_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_enhance_cli elevate3d)
# `elevate3d integrate` end to end: render → integrate convention round trip, bad input.
e3d_add_test(test_integrate_cli SOURCES integrate_cli_test.cpp LIBS elevate3d_io elevate3d_core)
target_compile_definitions(test_integrate_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_integrate_cli elevate3d)
# `elevate3d refine` end to end at 128 px and one view, and its refusals.
e3d_add_test(test_refine_cli SOURCES refine_cli_test.cpp LIBS elevate3d_io elevate3d_core)
target_compile_definitions(test_refine_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_refine_cli elevate3d)
# `elevate3d eval` end to end on spot at low resolution (its numbers recomputed from renders made
# here), on a sphere against scaled copies (geometry metrics derived by hand), and its refusals
# (issue 7).
e3d_add_test(test_eval_cli SOURCES eval_cli_test.cpp
  LIBS elevate3d_io elevate3d_render elevate3d_eval elevate3d_core)
target_compile_definitions(test_eval_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_eval_cli elevate3d)
# `elevate3d benchmark` on two tiny assets at a very low resolution (issue 7).
e3d_add_test(test_benchmark_cli SOURCES benchmark_cli_test.cpp LIBS elevate3d_io elevate3d_core)
target_compile_definitions(test_benchmark_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_benchmark_cli elevate3d)
# `elevate3d serve` and `--backend remote` end to end over loopback (issue 8).
e3d_add_test(test_serve_cli SOURCES serve_cli_test.cpp LIBS elevate3d_io elevate3d_core)
target_compile_definitions(test_serve_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_serve_cli elevate3d)
# `elevate3d report` on a tiny run, its eval, an unfinished run and a tiny benchmark; an unknown
# command (issue 18).
e3d_add_test(test_report_cli SOURCES report_cli_test.cpp LIBS elevate3d_core)
target_compile_definitions(test_report_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_report_cli elevate3d)
# `elevate3d unwrap` and the Khronos validator on degrade, refine and unwrap outputs (issue 18).
e3d_add_test(test_unwrap_cli SOURCES unwrap_cli_test.cpp
  LIBS elevate3d_io elevate3d_render elevate3d_eval elevate3d_core)
target_compile_definitions(test_unwrap_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_unwrap_cli elevate3d)
# `elevate3d batch` end to end (issue 19): two concurrent shards over five objects (one broken)
# and their merge, a killed shard's rerun against an uninterrupted run, a changed file.
e3d_add_test(test_batch_cli SOURCES batch_cli_test.cpp LIBS elevate3d_io elevate3d_core)
target_compile_definitions(test_batch_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_batch_cli elevate3d)
# SIGKILL inside fusion, the bake and the output writes, and a full disk (RLIMIT_FSIZE) at each
# output stage, then --resume: the same bytes (issue 20; the full trials: scripts/hard-stop-trials).
e3d_add_test(test_hard_stops_cli SOURCES hard_stop_cli_test.cpp LIBS nlohmann_json::nlohmann_json)
target_compile_definitions(test_hard_stops_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_hard_stops_cli elevate3d)
# The one camera format: a refine run's cameras through `render --cameras` and `integrate --camera`
# (issue 17).
e3d_add_test(test_cameras_cli SOURCES cameras_cli_test.cpp LIBS elevate3d_core)
target_compile_definitions(test_cameras_cli PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>")
add_dependencies(test_cameras_cli elevate3d)
