// Round-trip overhead of the Open Inference Protocol over loopback (issue 8):
//  1. one flux_velocity-sized call at 1024² — hidden_states 1×4096×128 (the latent with its depth
//     control), the prompt either as encoder_hidden_states 1×512×4096 + pooled 1×768 + txt_ids
//     (before issue 14) or as a prompt_id (after: the worker keeps the embeddings), img_ids,
//     timestep, guidance in; velocity 1×4096×64 out — against a stand-in server that decodes the
//     request and answers a velocity of the right shape (no model), in JSON and in the binary
//     tensor extension: what the protocol costs per sampler step;
//  2. the share of a built-in sampler run spent in the protocol: sample() with the in-process
//     builtin backend vs the remote backend against `elevate3d serve`'s server in this process.
//
// Usage: bench_remote [reps = 5] [builtin size = 128; 0: skip part 2] [builtin steps = 10]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

// Eigen (through backends/) before cpp-httplib, whose OpenSSL headers break Eigen's templates
// when they come first.
#include "backends/registry.hpp"

#include <httplib.h>

#include "diffusion/sampler.hpp"
#include "serving/client.hpp"
#include "models/remote/contract.hpp"
#include "serving/protocol.hpp"
#include "models/remote/server.hpp"

namespace {

using namespace e3d;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::vector<float> values(std::size_t n, float phase) {
  std::vector<float> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = std::sin(0.001f * static_cast<float>(i) + phase);
  return v;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// A stand-in velocity server: full protocol decode/encode, no model.
struct StandIn {
  StandIn() {
    http.Post(".*", [](const httplib::Request& req, httplib::Response& res) {
      std::optional<std::size_t> n;
      if (req.has_header("Inference-Header-Content-Length")) {
        n = std::stoull(req.get_header_value("Inference-Header-Content-Length"));
      }
      const oip::InferRequest r = oip::decode_request(req.body, n);
      const oip::Tensor* hs = oip::find_tensor(r.inputs, "hidden_states");
      oip::InferResponse out;
      out.model_name = "flux_velocity";
      std::vector<float> v = oip::to_float(*hs);
      const std::int64_t tokens = hs->shape[1];
      const std::int64_t k = hs->shape[2];
      std::vector<float> half(static_cast<std::size_t>(tokens) * 64);
      for (std::int64_t t = 0; t < tokens; ++t) {
        for (int c = 0; c < 64; ++c) half[t * 64 + c] = -v[t * k + c];
      }
      out.outputs.push_back(oip::fp32_tensor("velocity", {1, tokens, 64}, half));
      const bool b = oip::wants_binary(r, "velocity");
      const oip::WireMessage w = oip::encode_response(out, std::span<const bool>(&b, 1));
      if (w.json_size)
        res.set_header("Inference-Header-Content-Length", std::to_string(*w.json_size));
      res.set_content(w.body, w.json_size ? "application/octet-stream" : "application/json");
    });
    http.set_tcp_nodelay(true);  // as the real server (server.cpp)
    port = http.bind_to_any_port("127.0.0.1");
    thread = std::thread([this] { http.listen_after_bind(); });
    while (!http.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ~StandIn() {
    http.stop();
    thread.join();
  }
  httplib::Server http;
  int port = 0;
  std::thread thread;
};

void flux_sized(int reps) {
  StandIn server;
  const float sigma = 0.7f;
  const float guidance = 10.0f;
  oip::InferRequest base;
  base.inputs.push_back(oip::fp32_tensor("hidden_states", {1, 4096, 128}, values(4096 * 128, 0.f)));
  base.inputs.push_back(oip::fp32_tensor("timestep", {1}, std::span<const float>(&sigma, 1)));
  base.inputs.push_back(oip::fp32_tensor("guidance", {1}, std::span<const float>(&guidance, 1)));
  base.inputs.push_back(oip::fp32_tensor("img_ids", {4096, 3}, image_ids(128, 128)));
  base.outputs.push_back({"velocity", false});
  oip::InferRequest inline_text = base;
  inline_text.inputs.push_back(
      oip::fp32_tensor("encoder_hidden_states", {1, 512, 4096}, values(512 * 4096, 1.f)));
  inline_text.inputs.push_back(oip::fp32_tensor("pooled_projections", {1, 768}, values(768, 2.f)));
  inline_text.inputs.push_back(oip::fp32_tensor("txt_ids", {512, 3}, text_ids(512)));
  oip::InferRequest by_id = base;
  by_id.inputs.push_back(oip::bytes_tensor(
      "prompt_id", {"5d41402abc4b2a76b9719d911017c592ae9e1e4f5d6e8a1b2c3d4e5f60718293"}));
  std::printf(
      "## flux_velocity-sized call at 1024² over loopback (stand-in server, %d reps, "
      "median)\n\n",
      reps);
  std::printf(
      "| encoding | prompt | request MB | response MB | round trip s | encode s | decode s |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  for (const bool binary : {true, false}) {
    for (const bool id : {false, true}) {
      const oip::InferRequest& r = id ? by_id : inline_text;
      RemoteClientOptions o;
      o.endpoint = "http://127.0.0.1:" + std::to_string(server.port);
      o.binary = binary;
      const OipClient client(o);
      oip::InferRequest req = r;
      if (binary) {
        req.binary_output = true;
        req.outputs[0].binary = true;
      }
      std::vector<double> trip, enc, dec;
      std::size_t req_bytes = 0;
      std::size_t res_bytes = 0;
      for (int i = 0; i < reps; ++i) {
        auto t0 = Clock::now();
        const oip::WireMessage w = oip::encode_request(req, binary);
        enc.push_back(seconds_since(t0));
        req_bytes = w.body.size();
        t0 = Clock::now();
        const oip::InferResponse out = client.infer("flux_velocity", r);
        trip.push_back(seconds_since(t0));
        // The client's own response decode, timed separately on a re-encoded copy.
        const bool b = binary;
        const oip::WireMessage back = oip::encode_response(out, std::span<const bool>(&b, 1));
        res_bytes = back.body.size();
        t0 = Clock::now();
        (void)oip::decode_response(back.body, back.json_size);
        dec.push_back(seconds_since(t0));
      }
      std::printf("| %s | %s | %.2f | %.2f | %.3f | %.3f | %.3f |\n", binary ? "binary" : "JSON",
                  id ? "prompt id (after)" : "embeddings (before)",
                  static_cast<double>(req_bytes) / 1e6, static_cast<double>(res_bytes) / 1e6,
                  median(trip), median(enc), median(dec));
    }
  }
  std::printf(
      "\nround trip: client encode + HTTP + server decode/encode + client decode;\n"
      "encode: the request's encoding alone; decode: a response's decoding alone.\n\n");
}

Image texture(int n) {
  Image im(n, n, 3);
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      for (int c = 0; c < 3; ++c) {
        im.at(y, x, c) = static_cast<float>(0.5 + 0.3 * std::sin(0.2 * x + 0.13 * y + c) +
                                            0.15 * std::cos(0.05 * x * y / 4.0 + c));
      }
    }
  }
  return im;
}

void builtin_share(int size, int steps) {
  ServeOptions so;
  so.port = 0;
  ModelServer server(so);
  const int port = server.bind();
  std::thread t([&] { server.run(); });
  const Image im = texture(size);
  SamplerInput in;
  in.image = im;
  in.reference = texture(size);
  std::printf("## Built-in sampler run, %d×%d two-view grid, %d steps: in process vs remote\n\n",
              2 * size, size, steps);
  std::printf("| encoding | in-process s | remote s | protocol share |\n|---|---|---|---|\n");
  BackendConfig lc;
  ViewContext view;
  view.image = im;
  view.reference = in.reference;
  auto t0 = Clock::now();
  const std::unique_ptr<Backend> local = make_backend("builtin", lc);
  SamplerOptions o = local->sampler_defaults();
  o.steps = steps;
  o.strength = 1.0;  // every step runs
  (void)sample(local->codec(), *local->velocity_for(view), in, o);
  const double tl = seconds_since(t0);
  for (bool binary : {true, false}) {
    BackendConfig rc = lc;
    rc.remote.client.endpoint = "http://127.0.0.1:" + std::to_string(port);
    rc.remote.client.binary = binary;
    t0 = Clock::now();
    const std::unique_ptr<Backend> remote = make_backend("remote", rc);
    (void)sample(remote->codec(), *remote->velocity_for(view), in, o);
    const double tr = seconds_since(t0);
    std::printf("| %s | %.2f | %.2f | %.1f%% |\n", binary ? "binary" : "JSON", tl, tr,
                100.0 * (tr - tl) / tr);
  }
  std::printf(
      "\n(the remote run includes the server's prior build, cached after the first step; "
      "the share is (remote − in-process) / remote)\n");
  server.stop();
  t.join();
}

}  // namespace

int main(int argc, char** argv) {
  const int reps = argc > 1 ? std::max(1, std::atoi(argv[1])) : 5;
  const int size = argc > 2 ? std::max(16, std::atoi(argv[2])) : 128;
  const int steps = argc > 3 ? std::max(1, std::atoi(argv[3])) : 10;
  try {
    flux_sized(reps);
    if (argc <= 2 || std::atoi(argv[2]) > 0) builtin_share(size, steps);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_remote: %s\n", e.what());
    return 1;
  }
  return 0;
}
