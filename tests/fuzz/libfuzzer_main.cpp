// The libFuzzer program of one target (E3D_FUZZ_RUN names its run_ function, targets.hpp).
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>

#include "core/error.hpp"
#include "fuzz/targets.hpp"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);  // the readers warn on almost every fuzzed input
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    e3d::fuzz::E3D_FUZZ_RUN({data, size});
  } catch (const e3d::Error&) {
    // Refused with one of our errors: the expected outcome for most inputs.
  }
  return 0;
}
