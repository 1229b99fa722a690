// `elevate3d benchmark` (work in progress this session).
#include "apps/commands.hpp"
#include "core/error.hpp"

namespace e3d::cli {

Command add_benchmark(CLI::App& app) {
  (void)app;
  return [] { throw InputError("benchmark: not implemented yet"); };
}

}  // namespace e3d::cli
