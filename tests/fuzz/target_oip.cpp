// Fuzz target of the `serve` request path (targets.hpp).
#include <array>
#include <cstdlib>
#include <optional>
#include <string_view>

#include "core/error.hpp"
#include "fuzz/targets.hpp"
#include "serving/protocol.hpp"
#include "models/remote/server.hpp"

namespace e3d::fuzz {

namespace {

const ModelServer& server() {
  static const ModelServer s = [] {
    ServeOptions o;
    o.threads = 1;
    o.max_request_bytes = std::size_t{1} << 20;
    return ModelServer(o);
  }();
  return s;
}

// Routes by byte 0's low 3 bits: the four models' infer routes, metadata and health.
constexpr std::array<std::pair<std::string_view, std::string_view>, 8> kRoutes = {{
    {"POST", "/v2/models/flux_velocity/infer"},
    {"POST", "/v2/models/flux_vae_encode/infer"},
    {"POST", "/v2/models/flux_vae_decode/infer"},
    {"POST", "/v2/models/normals/versions/1/infer"},
    {"GET", "/v2/models/flux_velocity"},
    {"GET", "/v2/models/normals/ready"},
    {"GET", "/v2/health/ready"},
    {"POST", "/v2/models/nonexistent/infer"},
}};

}  // namespace

void run_oip(std::span<const std::uint8_t> input) {
  if (input.empty()) return;
  const std::uint8_t mode = input[0];
  input = input.subspan(1);
  std::optional<std::size_t> json_size;
  if ((mode & 8) != 0 && input.size() >= 4) {
    json_size = std::size_t{input[0]} | std::size_t{input[1]} << 8 | std::size_t{input[2]} << 16 |
                std::size_t{input[3]} << 24;
    input = input.subspan(4);
  }
  const std::string_view body(reinterpret_cast<const char*>(input.data()), input.size());
  const auto& [method, path] = kRoutes[mode & 7];
  // handle() never throws and answers malformed requests with 4xx; a 500 is a model that met an
  // input validation let through.
  const ServeReply reply = server().handle(method, path, body, json_size);
  if (reply.status >= 500) std::abort();
  try {
    (void)oip::decode_request(body, json_size);
  } catch (const InputError&) {
  }
}

}  // namespace e3d::fuzz
