#pragma once
// The Khronos glTF-Validator for the tests (issue 18): tests/tools/validate_gltf.mjs run by node
// with the npm package gltf-validator of the repository's node_modules (package-lock.json,
// installed by scripts/install-deps). Required: a test that cannot run it fails, it does not skip.

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace testing_fixture {

struct GltfValidation {
  bool ran = false;    // the validator loaded and read the file
  int errors = -1;     // numErrors of its report
  int warnings = -1;   // numWarnings
  std::string output;  // its JSON line (messages included), or why it did not run
};

// The count `"key":N` in the validator's JSON line, or -1.
inline int validation_count(const std::string& line, const std::string& key) {
  const std::size_t i = line.find("\"" + key + "\":");
  if (i == std::string::npos) return -1;
  return std::atoi(line.c_str() + i + key.size() + 3);
}

inline GltfValidation validate_gltf(const std::filesystem::path& file) {
  const std::string script = std::string(E3D_TEST_DATA_DIR) + "/../tools/validate_gltf.mjs";
  const std::string cmd = "node '" + script + "' '" + file.string() + "' 2>&1";
  GltfValidation v;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (pipe == nullptr) {
    v.output = "cannot start node";
    return v;
  }
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) v.output.append(buf.data(), n);
  const int status = ::pclose(pipe);
  v.ran = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  if (!v.ran) {
    v.output = "the glTF validator did not run (" + cmd + "): " + v.output +
               " — scripts/install-deps installs node and node_modules";
    return v;
  }
  v.errors = validation_count(v.output, "numErrors");
  v.warnings = validation_count(v.output, "numWarnings");
  return v;
}

}  // namespace testing_fixture
