include(GoogleTest)

# Tests find their fixtures through this definition, so they run from any directory.
set(E3D_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)
set(E3D_EXAMPLES_DIR ${PROJECT_SOURCE_DIR}/examples)

# e3d_add_test(name SOURCES ... LIBS ...): one GoogleTest executable registered with CTest.
function(e3d_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE elevate3d_options ${ARG_LIBS} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE E3D_TEST_DATA_DIR="${E3D_TEST_DATA_DIR}"
    E3D_EXAMPLES_DIR="${E3D_EXAMPLES_DIR}")
  # Passive OpenMP waits: spinning idle threads doubled the CPU time of several binaries on two
  # shared cores (and the suite runs tests in parallel).
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS ${name} ENVIRONMENT OMP_WAIT_POLICY=passive)
endfunction()

add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(render)
add_subdirectory(geometry)
add_subdirectory(eval)
add_subdirectory(views)
add_subdirectory(serving)
add_subdirectory(models)
add_subdirectory(diffusion)
add_subdirectory(backends)
add_subdirectory(texture)
add_subdirectory(pipeline)
add_subdirectory(apps)
add_subdirectory(report)
add_subdirectory(deploy)
if(NOT ELEVATE3D_FUZZ)  # the fuzz build adds tests/fuzz itself
  add_subdirectory(fuzz)
endif()
