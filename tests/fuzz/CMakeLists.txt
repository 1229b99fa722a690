# Fuzz targets (issue 20, targets.hpp). Normal build: test_fuzz_replay replays the regression corpus
# tests/fuzz_corpus/<target>/ through the same entry points. With -DELEVATE3D_FUZZ=ON (clang; the
# whole project is then compiled with libFuzzer coverage, ASan and UBSan): one libFuzzer program
# per target, fuzz_<target>; scripts/fuzz configures, builds and runs them.
set(E3D_FUZZ_CORPUS_DIR ${PROJECT_SOURCE_DIR}/tests/fuzz_corpus)

if(NOT ELEVATE3D_FUZZ)
  e3d_add_test(test_fuzz_replay
    SOURCES replay_test.cpp fuzz_files.cpp target_models.cpp target_image.cpp target_oip.cpp
            target_config.cpp
    LIBS elevate3d_io elevate3d_serve elevate3d_pipeline spdlog::spdlog)
  target_include_directories(test_fuzz_replay PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(test_fuzz_replay PRIVATE E3D_FUZZ_CORPUS_DIR="${E3D_FUZZ_CORPUS_DIR}")
  return()
endif()

# The configuration parser alone (elevate3d_pipeline would link the whole loop).
find_package(yaml-cpp REQUIRED)
add_library(e3d_fuzz_config_only STATIC ${PROJECT_SOURCE_DIR}/src/pipeline/config.cpp)
target_link_libraries(e3d_fuzz_config_only PUBLIC elevate3d_core PRIVATE yaml-cpp)

function(e3d_add_fuzzer name run)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(fuzz_${name} libfuzzer_main.cpp ${ARG_SOURCES})
  target_compile_definitions(fuzz_${name} PRIVATE E3D_FUZZ_RUN=${run})
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(fuzz_${name} PRIVATE elevate3d_options ${ARG_LIBS} spdlog::spdlog)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endfunction()

e3d_add_fuzzer(gltf run_gltf SOURCES target_models.cpp fuzz_files.cpp LIBS elevate3d_io)
e3d_add_fuzzer(obj run_obj SOURCES target_models.cpp fuzz_files.cpp LIBS elevate3d_io)
e3d_add_fuzzer(ply run_ply SOURCES target_models.cpp fuzz_files.cpp LIBS elevate3d_io)
e3d_add_fuzzer(image run_image SOURCES target_image.cpp LIBS elevate3d_io)
e3d_add_fuzzer(oip run_oip SOURCES target_oip.cpp LIBS elevate3d_serve)
e3d_add_fuzzer(config run_config SOURCES target_config.cpp LIBS e3d_fuzz_config_only)
