# `elevate3d report` (issue 18): static report pages of runs, evaluations and benchmarks.
add_library(elevate3d_report STATIC
  report.cpp
  page.cpp
  tables.cpp
  embed.cpp
)
target_link_libraries(elevate3d_report
  PUBLIC elevate3d_core
  PRIVATE elevate3d_options elevate3d_io elevate3d_render elevate3d_pipeline
          nlohmann_json::nlohmann_json spdlog::spdlog opencv_core opencv_imgproc)

# The viewers' script: three.js (from the repository's node_modules, installed by
# scripts/install-deps with `npm ci` from package-lock.json) and web/viewer.js, bundled by esbuild
# into one classic script (pages opened from file:// cannot load ES modules; bin/esbuild is the
# native binary, or a node script where npm did not run its install script) and compiled into the
# library, so that the binary writes it into every report and needs no files at run time.
find_program(NODE_EXECUTABLE node)
set(node_modules ${PROJECT_SOURCE_DIR}/node_modules)
set(bundle ${CMAKE_CURRENT_BINARY_DIR}/viewer.bundle.js)
set(bundle_cpp ${CMAKE_CURRENT_BINARY_DIR}/viewer_bundle.cpp)
if(NODE_EXECUTABLE AND EXISTS ${node_modules}/esbuild/bin/esbuild
   AND EXISTS ${node_modules}/three/package.json)
  add_custom_command(OUTPUT ${bundle_cpp}
    COMMAND ${node_modules}/esbuild/bin/esbuild
            ${CMAKE_CURRENT_SOURCE_DIR}/web/viewer.js --bundle --format=iife --minify
            --target=es2020 --charset=ascii --log-level=warning --outfile=${bundle}
    COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/web/embed.mjs ${bundle}
            ${node_modules}/three/LICENSE ${bundle_cpp}
    DEPENDS web/viewer.js web/embed.mjs ${PROJECT_SOURCE_DIR}/package-lock.json
            ${node_modules}/three/package.json
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    COMMENT "Bundling three.js and the report's viewer (esbuild)"
    VERBATIM)
else()
  message(WARNING "node or node_modules (three, esbuild) not found: `elevate3d report` will refuse "
                  "to run and its browser test will fail; run scripts/install-deps, then configure "
                  "again")
  file(WRITE ${bundle_cpp}
       "#include \"report/embed.hpp\"\n"
       "namespace e3d::report {\n"
       "std::string_view viewer_script() { return {}; }\n"
       "std::string_view three_license() { return {}; }\n"
       "}  // namespace e3d::report\n")
endif()
target_sources(elevate3d_report PRIVATE ${bundle_cpp})
