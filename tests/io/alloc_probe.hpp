#pragma once
// The largest single request made to the global operator new since the last reset, for tests
// that check a reader refuses a size lie *before* allocating for it. alloc_probe.cpp replaces
// operator new for the whole test program; under AddressSanitizer (which owns operator new) the
// probe is off and active() is false.

#include <cstddef>

namespace e3d::test {

[[nodiscard]] bool allocation_probe_active();
void reset_largest_allocation();
[[nodiscard]] std::size_t largest_allocation();

}  // namespace e3d::test
