# End-to-end tests of the command-line tool: run the real binary, check exit codes and outputs.
e3d_add_test(test_cli SOURCES cli_test.cpp LIBS elevate3d_io elevate3d_core)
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
