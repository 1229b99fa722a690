#include "io/alloc_probe.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

#if defined(__SANITIZE_ADDRESS__)
#define E3D_ALLOC_PROBE 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define E3D_ALLOC_PROBE 0
#endif
#endif
#ifndef E3D_ALLOC_PROBE
#define E3D_ALLOC_PROBE 1
#endif

namespace {

std::atomic<std::size_t> g_largest{0};

}  // namespace

namespace e3d::test {

bool allocation_probe_active() { return E3D_ALLOC_PROBE != 0; }
void reset_largest_allocation() { g_largest.store(0); }
std::size_t largest_allocation() { return g_largest.load(); }

}  // namespace e3d::test

#if E3D_ALLOC_PROBE
// The replaceable global allocation functions (the array forms call these by default).
void* operator new(std::size_t n) {
  std::size_t seen = g_largest.load(std::memory_order_relaxed);
  while (n > seen && !g_largest.compare_exchange_weak(seen, n, std::memory_order_relaxed)) {
  }
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#endif
