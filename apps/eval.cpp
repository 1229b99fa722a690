// `elevate3d eval` (work in progress this session).
#include "apps/commands.hpp"
#include "core/error.hpp"

namespace e3d::cli {

Command add_eval(CLI::App& app) {
  (void)app;
  return [] { throw InputError("eval: not implemented yet"); };
}

}  // namespace e3d::cli
