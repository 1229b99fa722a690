# The cluster recipes (deploy/slurm, deploy/kubernetes; issue 19): the manifests parsed and their
# command lines run against `elevate3d batch`, the Slurm scripts with stand-ins for srun/sbatch.
if(TARGET elevate3d)
  find_package(yaml-cpp REQUIRED)
  e3d_add_test(test_deploy_manifests SOURCES manifests_test.cpp
    LIBS elevate3d_pipeline yaml-cpp nlohmann_json::nlohmann_json)
  target_compile_definitions(test_deploy_manifests PRIVATE E3D_CLI="$<TARGET_FILE:elevate3d>"
    E3D_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(test_deploy_manifests elevate3d)
endif()

# Tests of the GPU worker (deploy/flux-worker) with its stand-in models (issue 8).
#
# The worker needs a python3 that can import numpy (Debian: python3-numpy). A python3 earlier on
# PATH (pyenv, a virtualenv) may lack it, so each candidate is asked to import numpy and the first
# that can is used; E3D_PYTHON3 overrides the choice. Without one the worker tests are skipped.
set(E3D_PYTHON3 "" CACHE FILEPATH
  "python3 with numpy for the GPU worker tests (deploy/flux-worker)")
if(NOT E3D_PYTHON3)
  find_program(E3D_PATH_PYTHON3 NAMES python3)
  foreach(candidate /usr/bin/python3 ${E3D_PATH_PYTHON3})
    if(EXISTS "${candidate}")
      execute_process(COMMAND "${candidate}" -c "import numpy" RESULT_VARIABLE numpy_missing
        OUTPUT_QUIET ERROR_QUIET)
      if(numpy_missing EQUAL 0)
        set(E3D_PYTHON3 "${candidate}" CACHE FILEPATH
          "python3 with numpy for the GPU worker tests (deploy/flux-worker)" FORCE)
        break()
      endif()
    endif()
  endforeach()
endif()
if(NOT E3D_PYTHON3)
  message(STATUS "No python3 with numpy found: the GPU worker tests (tests/deploy) are skipped")
  return()
endif()
message(STATUS "GPU worker tests use ${E3D_PYTHON3}")

set(E3D_FLUX_WORKER ${PROJECT_SOURCE_DIR}/deploy/flux-worker/server.py)

# The protocol layer and the stand-in models, in Python, through HTTP.
add_test(NAME deploy_flux_worker
  COMMAND ${E3D_PYTHON3} -B -W error::ResourceWarning ${CMAKE_CURRENT_SOURCE_DIR}/test_worker.py)
set_tests_properties(deploy_flux_worker PROPERTIES LABELS deploy_flux_worker TIMEOUT 120)

# The C++ client of the remote backend (src/models/remote) against the worker's stand-ins.
if(TARGET elevate3d_remote)
  e3d_add_test(remote_worker_test SOURCES remote_worker_test.cpp LIBS elevate3d_remote)
  target_compile_definitions(remote_worker_test PRIVATE E3D_PYTHON3="${E3D_PYTHON3}"
    E3D_FLUX_WORKER="${E3D_FLUX_WORKER}")
endif()

# `elevate3d refine --backend remote` and `elevate3d doctor` against the worker's stand-ins, end
# to end (issue 14).
if(TARGET elevate3d)
  e3d_add_test(refine_standin_test SOURCES refine_standin_test.cpp
    LIBS elevate3d_io elevate3d_remote elevate3d_core nlohmann_json::nlohmann_json)
  target_compile_definitions(refine_standin_test PRIVATE E3D_PYTHON3="${E3D_PYTHON3}"
    E3D_FLUX_WORKER="${E3D_FLUX_WORKER}" E3D_CLI="$<TARGET_FILE:elevate3d>")
  add_dependencies(refine_standin_test elevate3d)
endif()
