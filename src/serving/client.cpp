#include "serving/client.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <random>
#include <thread>
#include <utility>

#include <httplib.h>

#include "core/error.hpp"

namespace e3d {

namespace {

// Splits seconds into the (sec, usec) pair cpp-httplib takes.
std::pair<time_t, time_t> split_seconds(double s) {
  const double clamped = std::max(0.001, s);
  const auto sec = static_cast<time_t>(std::floor(clamped));
  const auto usec = static_cast<time_t>(std::lround((clamped - static_cast<double>(sec)) * 1e6));
  return {sec, std::min<time_t>(usec, 999'999)};
}

bool retryable_status(int status) {
  return status == 429 || status == 502 || status == 503 || status == 504;
}

// Retry-After as delta-seconds ("3"; a fraction such as "0.5" is taken too); nullopt for an
// HTTP date or anything else (then the exponential backoff applies).
std::optional<double> retry_after_seconds(const std::string& value) {
  if (value.empty()) return std::nullopt;
  try {
    std::size_t used = 0;
    const double s = std::stod(value, &used);
    if (used != value.size() || !std::isfinite(s) || s < 0.0) return std::nullopt;
    return s;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

// A uniform number in [0, 1) (a retry's jitter; rare enough that a random_device per call costs
// nothing, and no generator state is shared between threads).
double unit_random() {
  std::random_device rd;
  return std::uniform_real_distribution<double>(0.0, 1.0)(rd);
}

}  // namespace

double retry_wait_seconds(const RemoteClientOptions& options, int retry, double retry_after_s,
                          double u) {
  const double base = retry_after_s >= 0.0
                          ? retry_after_s
                          : options.backoff_s * std::pow(2.0, std::max(0, retry - 1));
  return std::min(options.max_retry_wait_s, base * (1.0 + options.retry_jitter * u));
}

OipClient::OipClient(RemoteClientOptions options) : options_(std::move(options)) {
  std::string e = options_.endpoint;
  const bool http = e.rfind("http://", 0) == 0;
  const bool https = e.rfind("https://", 0) == 0;
  if (!http && !https) {
    throw InputError("remote endpoint '" + e +
                     "' must start with http:// or https:// (for example http://127.0.0.1:8000)");
  }
  const std::size_t host_start = http ? 7 : 8;
  const std::size_t slash = e.find('/', host_start);
  scheme_host_port_ = e.substr(0, slash);
  if (scheme_host_port_.size() <= host_start) {
    throw InputError("remote endpoint '" + e + "' has no host");
  }
  if (slash != std::string::npos) {
    prefix_ = e.substr(slash);
    while (!prefix_.empty() && prefix_.back() == '/') prefix_.pop_back();
  }
  if (options_.connect_timeout_s <= 0.0 || options_.call_timeout_s <= 0.0) {
    throw InputError("remote timeouts must be > 0 seconds");
  }
  if (options_.retries < 0 || options_.backoff_s < 0.0 || !(options_.retry_jitter >= 0.0) ||
      !(options_.max_retry_wait_s >= 0.0)) {
    throw InputError("remote retries, backoff, jitter and the longest wait must be ≥ 0");
  }
}

std::string OipClient::where(const std::string& model) const {
  return "endpoint " + options_.endpoint + (model.empty() ? "" : ", model '" + model + "'");
}

OipClient::Reply OipClient::send(const std::string& method, const std::string& path,
                                 const std::string& model, const oip::WireMessage* body) const {
  std::string last_error;
  double retry_after = -1.0;  // the last answer's Retry-After; negative: none
  for (int attempt = 0; attempt <= options_.retries; ++attempt) {
    if (attempt > 0) {
      const double wait = retry_wait_seconds(options_, attempt, retry_after, unit_random());
      std::this_thread::sleep_for(std::chrono::duration<double>(wait));
      retry_after = -1.0;
    }
    httplib::Client cli(scheme_host_port_);
    const auto [cs, cus] = split_seconds(options_.connect_timeout_s);
    const auto [rs, rus] = split_seconds(options_.call_timeout_s);
    cli.set_connection_timeout(cs, cus);
    cli.set_read_timeout(rs, rus);
    cli.set_write_timeout(rs, rus);
    // Headers and body go out in separate writes; without TCP_NODELAY, Nagle's algorithm and
    // the peer's delayed ACK add tens of milliseconds per call.
    cli.set_tcp_nodelay(true);
    if (!options_.bearer_token.empty()) cli.set_bearer_token_auth(options_.bearer_token);
    httplib::Headers headers;
    httplib::Result res = [&] {
      if (method == "GET") return cli.Get(prefix_ + path, headers);
      std::string type = "application/json";
      if (body->json_size) {
        headers.emplace(std::string(oip::kHeaderLengthHeader), std::to_string(*body->json_size));
        type = "application/octet-stream";
      }
      return cli.Post(prefix_ + path, headers, body->body, type);
    }();
    if (!res) {
      last_error = httplib::to_string(res.error());
      if (res.error() == httplib::Error::Read) {
        last_error += " (no answer within the call timeout of " +
                      std::to_string(options_.call_timeout_s) + " s?)";
      }
      continue;
    }
    Reply r;
    r.status = res->status;
    r.body = std::move(res->body);
    if (res->has_header(std::string(oip::kHeaderLengthHeader).c_str())) {
      const std::string v = res->get_header_value(std::string(oip::kHeaderLengthHeader).c_str());
      try {
        r.json_size = static_cast<std::size_t>(std::stoull(v));
      } catch (const std::exception&) {
        throw BackendError(where(model) + ": bad " + std::string(oip::kHeaderLengthHeader) +
                           " header '" + v + "'");
      }
    }
    if (retryable_status(r.status) && attempt < options_.retries) {
      last_error = "HTTP " + std::to_string(r.status) + ": " + oip::decode_error(r.body);
      retry_after = retry_after_seconds(res->get_header_value("Retry-After")).value_or(-1.0);
      continue;
    }
    return r;
  }
  throw BackendError(where(model) + ": " + method + " " + prefix_ + path + " failed after " +
                     std::to_string(options_.retries + 1) + " attempt(s): " + last_error +
                     " (is `elevate3d serve` or the inference server running there?)");
}

bool OipClient::ready() const {
  try {
    return send("GET", "/v2/health/ready", "", nullptr).status == 200;
  } catch (const BackendError&) {
    return false;
  }
}

oip::ModelMetadata OipClient::metadata(const std::string& model) const {
  const Reply r = send("GET", "/v2/models/" + model, model, nullptr);
  if (r.status != 200) {
    throw RemoteStatusError(r.status, where(model) + ": metadata request answered HTTP " +
                                          std::to_string(r.status) + ": " +
                                          oip::decode_error(r.body));
  }
  try {
    return oip::decode_metadata(r.body);
  } catch (const InputError& e) {
    throw BackendError(where(model) + ": unreadable metadata: " + e.what());
  }
}

oip::InferResponse OipClient::infer(const std::string& model, oip::InferRequest req) const {
  if (options_.binary) {
    req.binary_output = true;
    for (oip::RequestedOutput& o : req.outputs) o.binary = true;
  }
  const oip::WireMessage body = oip::encode_request(req, options_.binary);
  const Reply r = send("POST", "/v2/models/" + model + "/infer", model, &body);
  if (r.status != 200) {
    throw RemoteStatusError(r.status, where(model) + ": inference answered HTTP " +
                                          std::to_string(r.status) + ": " +
                                          oip::decode_error(r.body));
  }
  try {
    return oip::decode_response(r.body, r.json_size);
  } catch (const InputError& e) {
    throw BackendError(where(model) + ": unreadable inference response: " + e.what());
  }
}

}  // namespace e3d
