// `elevate3d serve` (work in progress this session).
#include "apps/commands.hpp"
#include "core/error.hpp"

namespace e3d::cli {

Command add_serve(CLI::App& app) {
  (void)app;
  return [] { throw InputError("serve: not implemented yet"); };
}

}  // namespace e3d::cli
