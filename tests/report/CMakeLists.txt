# The report page in Chromium (issue 18): tests/report/report_browser_test.mjs, run by node with
# playwright-core from node_modules and Debian's chromium (both installed by scripts/install-deps).
# A machine without them fails this test; it is never skipped. Its screenshot:
# build/tests/report/report_browser/screenshot.png.
find_program(NODE_EXECUTABLE node)
add_test(NAME report_browser
  COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/report_browser_test.mjs
          --cli $<TARGET_FILE:elevate3d> --example ${E3D_EXAMPLES_DIR}/spot/spot.obj
          --out ${CMAKE_CURRENT_BINARY_DIR}/report_browser)
set_tests_properties(report_browser PROPERTIES LABELS report_browser
  ENVIRONMENT OMP_WAIT_POLICY=passive)
