# cpp-httplib: Debian ships it compiled (libcpp-httplib.so, built with OpenSSL, zlib and brotli
# support), not header-only; its pkg-config file carries the matching CPPHTTPLIB_* definitions,
# which must be used, since they change the library's class layouts. GLOBAL: the tests use it too.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

# The transport of the Open Inference Protocol (KServe v2 REST): the codec of its JSON and
# binary-extension messages, the HTTP client with retries, and the HTTP server with its bounded
# queue. It knows tensors and requests, not models: the model contract on top of it (which model
# takes which tensors) is src/models/remote/.
add_library(elevate3d_serving STATIC
  protocol.cpp
  protocol_tensor.cpp
  client.cpp
  admission.cpp
  transport.cpp
)
target_link_libraries(elevate3d_serving
  PUBLIC elevate3d_core
  PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)
