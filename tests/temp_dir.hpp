#pragma once
// A scratch directory for one test: <system temp>/<prefix>_<name>_<pid>, emptied first, so that
// tests running in parallel processes never share one.

#include <unistd.h>

#include <filesystem>
#include <string>

namespace testing_fixture {

inline std::filesystem::path fresh_dir(const std::string& prefix, const std::string& name,
                                       bool create = true) {
  const std::filesystem::path d = std::filesystem::temp_directory_path() /
                                  (prefix + "_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  if (create) std::filesystem::create_directories(d);
  return d;
}

}  // namespace testing_fixture
