#pragma once
// Internal to pipeline/config*.cpp: one entry of the key table (config_keys.cpp), which maps a
// YAML key onto one field of the run configuration's option structs, with its range and its
// description; config.cpp reads, writes and checks configurations through it.

#include <functional>
#include <string>
#include <vector>

#include "pipeline/config.hpp"

namespace e3d::config_detail {

struct Entry {
  ConfigKey info;
  std::function<std::string(const RefineConfig&)> get;
  std::function<void(RefineConfig&, const std::string&)> set;
};

// Every key, in the order of configs/default.yaml.
const std::vector<Entry>& entries();

}  // namespace e3d::config_detail
