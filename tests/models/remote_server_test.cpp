// `elevate3d serve`'s server (models/remote/server.hpp) and the remote backend's client
// (models/remote/remote_backend.hpp) over loopback: bad requests answered 4xx while the server
// keeps serving, the remote models equal to the in-process built-in ones, concurrency, and the
// client against servers that are down, slow, failing or briefly unavailable.

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

// Eigen (through backends/) before cpp-httplib: OpenSSL's headers, which httplib pulls in,
// define macros that break Eigen's templates when they come first.
#include "backends/registry.hpp"

#include <httplib.h>

#include "core/error.hpp"
#include "diffusion/sampler.hpp"
#include "models/luminance_relief.hpp"
#include "models/pixel_codec.hpp"
#include "serving/client.hpp"
#include "models/remote/contract.hpp"
#include "serving/protocol.hpp"
#include "models/remote/remote_backend.hpp"
#include "models/remote/server.hpp"

namespace e3d {
namespace {

ViewContext view_of(const Image& im) {
  ViewContext v;
  v.image = im;
  return v;
}

Image texture(int h, int w, double phase) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        const double v = 0.5 + 0.25 * std::sin(0.45 * x + 0.3 * y + c + phase) +
                         0.15 * std::cos(0.11 * x * y / 8.0 + 2 * c);
        im.at(y, x, c) = static_cast<float>(std::clamp(v, 0.0, 1.0));
      }
    }
  }
  return im;
}

float max_abs_diff(std::span<const float> a, std::span<const float> b) {
  EXPECT_EQ(a.size(), b.size());
  float m = 0.0f;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    m = std::max(m, std::abs(a[i] - b[i]));
  }
  return m;
}

class Serve : public ::testing::Test {
 protected:
  void start(ServeOptions o = {}) {
    o.host = "127.0.0.1";
    o.port = 0;
    server_ = std::make_unique<ModelServer>(o);
    port_ = server_->bind();
    thread_ = std::thread([this] { server_->run(); });
  }
  void SetUp() override {
    ServeOptions o;
    o.max_request_bytes = 4 << 20;
    start(o);
  }
  void TearDown() override {
    server_->stop();
    thread_.join();
  }
  std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port_); }
  BackendConfig remote_config() const {
    BackendConfig c;
    c.remote.client.endpoint = endpoint();
    c.remote.client.call_timeout_s = 60;
    return c;
  }
  httplib::Result post(const std::string& path, const std::string& body,
                       const std::string& type = "application/json",
                       httplib::Headers headers = {}) {
    httplib::Client cli("127.0.0.1", port_);
    return cli.Post(path, headers, body, type);
  }
  // The next request still works: the server survived whatever came before.
  void expect_serving() {
    httplib::Client cli("127.0.0.1", port_);
    auto r = cli.Get("/v2/health/ready");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
  }
  void expect_error(const httplib::Result& r, int status, const std::string& part) {
    ASSERT_TRUE(r) << httplib::to_string(r.error());
    EXPECT_EQ(r->status, status) << r->body;
    EXPECT_NE(oip::decode_error(r->body).find(part), std::string::npos) << r->body;
    EXPECT_NE(r->body.find("\"error\""), std::string::npos) << r->body;
    expect_serving();
  }

  std::unique_ptr<ModelServer> server_;
  std::thread thread_;
  int port_ = 0;
};

TEST_F(Serve, HealthMetadataAndRoutes) {
  httplib::Client cli("127.0.0.1", port_);
  auto live = cli.Get("/v2/health/live");
  ASSERT_TRUE(live);
  EXPECT_EQ(live->status, 200);
  auto meta = cli.Get("/v2/models/flux_velocity");
  ASSERT_TRUE(meta);
  const oip::ModelMetadata m = oip::decode_metadata(meta->body);
  EXPECT_EQ(m.platform, kBuiltinPlatform);
  EXPECT_NO_THROW(check_metadata(m, ModelRole::velocity, "test"));
  auto enc = cli.Get("/v2/models/flux_vae_encode/versions/1");
  ASSERT_TRUE(enc);
  EXPECT_EQ(oip::decode_metadata(enc->body).downsampling_factor, 1);
  auto unknown = cli.Get("/v2/models/flux_text_encode");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404);
  EXPECT_NE(unknown->body.find("unknown model 'flux_text_encode'"), std::string::npos);
  auto get_infer = cli.Get("/v2/models/normals/infer");
  ASSERT_TRUE(get_infer);
  EXPECT_EQ(get_infer->status, 405);
}

TEST_F(Serve, BadRequestsGet4xxAndTheServerKeepsServing) {
  const std::string infer = "/v2/models/normals/infer";
  expect_error(post(infer, "{\"inputs\": [ {"), 400, "malformed JSON");
  expect_error(post("/v2/models/nope/infer", R"({"inputs":[]})"), 404, "unknown model 'nope'");
  // Wrong datatype.
  expect_error(post(infer, R"({"inputs":[
      {"name":"image","datatype":"FP64","shape":[1,3,1,1],"data":[0,0,0]},
      {"name":"foreground","datatype":"FP32","shape":[1,1,1,1],"data":[1]}]})"),
               400, "input 'image' is FP64, model 'normals' takes FP32");
  // Shape mismatch against the metadata, and between the inputs.
  expect_error(post(infer, R"({"inputs":[
      {"name":"image","datatype":"FP32","shape":[1,4,1,1],"data":[0,0,0,0]},
      {"name":"foreground","datatype":"FP32","shape":[1,1,1,1],"data":[1]}]})"),
               400, "input 'image' has shape [1, 4, 1, 1], model 'normals' takes [1, 3, -1, -1]");
  expect_error(post(infer, R"({"inputs":[
      {"name":"image","datatype":"FP32","shape":[1,3,1,2],"data":[0,0,0,0,0,0]},
      {"name":"foreground","datatype":"FP32","shape":[1,1,1,1],"data":[1]}]})"),
               400, "does not match image");
  // Data that does not fill the declared shape.
  expect_error(post(infer, R"({"inputs":[
      {"name":"image","datatype":"FP32","shape":[1,3,2,2],"data":[0,0,0]}]})"),
               400, "3 elements in \"data\" for shape [1, 3, 2, 2]");
  // Missing and unknown inputs, unknown requested output.
  expect_error(post(infer, R"({"inputs":[
      {"name":"image","datatype":"FP32","shape":[1,3,1,1],"data":[0,0,0]}]})"),
               400, "needs input 'foreground'");
  expect_error(post(infer, R"({"inputs":[
      {"name":"rgb","datatype":"FP32","shape":[1,3,1,1],"data":[0,0,0]}]})"),
               400, "has no input 'rgb'");
  expect_error(post(infer, R"({"inputs":[
      {"name":"image","datatype":"FP32","shape":[1,3,1,1],"data":[0,0,0]},
      {"name":"foreground","datatype":"FP32","shape":[1,1,1,1],"data":[1]}],
      "outputs":[{"name":"depth"}]})"),
               400, "has no output 'depth'");
  // Truncated binary payload: the JSON promises 12 bytes, 7 follow.
  const std::string h = R"({"inputs":[
      {"name":"image","datatype":"FP32","shape":[1,3,1,1],"parameters":{"binary_data_size":12}},
      {"name":"foreground","datatype":"FP32","shape":[1,1,1,1],"parameters":{"binary_data_size":4}}]})";
  expect_error(post(infer, h + "1234567", "application/octet-stream",
                    {{"Inference-Header-Content-Length", std::to_string(h.size())}}),
               400, "truncated");
  expect_error(
      post(infer, h, "application/octet-stream", {{"Inference-Header-Content-Length", "nonsense"}}),
      400, "not a byte count");
  // NaN in the data (JSON cannot carry it; binary can).
  std::string nan_body = h;
  const float vals[4] = {0.5f, std::nanf(""), 0.5f, 1.0f};
  nan_body.append(reinterpret_cast<const char*>(vals), 16);
  expect_error(post(infer, nan_body, "application/octet-stream",
                    {{"Inference-Header-Content-Length", std::to_string(h.size())}}),
               400, "NaN");
  // Oversized body: above the 4 MiB limit of this fixture.
  expect_error(post(infer, std::string(5 << 20, ' ')), 413, "exceeds the server's limit");
  // The velocity without any exemplar, a bad σ and inconsistent img_ids.
  const std::string v = "/v2/models/flux_velocity/infer";
  const std::string hs = R"({"name":"hidden_states","datatype":"FP32","shape":[1,1,12],
      "data":[0,0,0,0,0,0,0,0,0,0,0,0]})";
  const std::string ids = R"({"name":"img_ids","datatype":"FP32","shape":[1,3],"data":[0,0,0]})";
  expect_error(post(v, "{\"inputs\":[" + hs + "," + ids +
                           R"(,{"name":"timestep","datatype":"FP32","shape":[1],"data":[0.5]}]})"),
               400, "needs the images its prior is built from");
  expect_error(post(v, "{\"inputs\":[" + hs + "," + ids +
                           R"(,{"name":"timestep","datatype":"FP32","shape":[1],"data":[500]}]})"),
               400, "timestep must be σ in (0, 1]");
  expect_error(
      post(v, "{\"inputs\":[" + hs +
                  R"(,{"name":"img_ids","datatype":"FP32","shape":[2,3],"data":[0,0,0,0,0,1]})" +
                  R"(,{"name":"timestep","datatype":"FP32","shape":[1],"data":[0.5]}]})"),
      400, "img_ids has 2 rows");
  // An exemplar smaller than a patch: the builtin prior refuses it (InputError → 400).
  expect_error(
      post(v, "{\"inputs\":[" + hs + "," + ids +
                  R"(,{"name":"timestep","datatype":"FP32","shape":[1],"data":[0.5]})" +
                  R"(,{"name":"exemplar","datatype":"FP32","shape":[1,3,1,1],"data":[0,0,0]}]})"),
      400, "");
}

TEST_F(Serve, RemoteModelsEqualTheInProcessBuiltins) {
  const Image im = texture(32, 48, 0.0);
  BackendConfig local_cfg;
  local_cfg.exemplars = {texture(24, 24, 1.0), texture(24, 24, 2.0)};
  const std::unique_ptr<Backend> local = make_backend("builtin", local_cfg);
  BackendConfig rc = remote_config();
  rc.exemplars = local_cfg.exemplars;
  const std::unique_ptr<Backend> remote = make_backend("remote", rc);
  EXPECT_EQ(remote->codec().downsampling_factor(), 1);
  EXPECT_EQ(remote->codec().channels(), 3);
  EXPECT_EQ(remote->sampler_defaults().strength, builtin_sampler_defaults().strength);
  EXPECT_EQ(remote->sampler_defaults().color_fix_sigma,
            builtin_prior_sampler_defaults().color_fix_sigma);
  EXPECT_EQ(remote->sampler_defaults().time_shift, false);
  const std::unique_ptr<VelocityModel> lv = local->velocity_for(view_of(im));
  const std::unique_ptr<VelocityModel> rv = remote->velocity_for(view_of(im));

  const Latent zl = local->codec().encode(im);
  const Latent zr = remote->codec().encode(im);
  EXPECT_LE(max_abs_diff(zl.data(), zr.data()), 1e-6f);
  EXPECT_LE(max_abs_diff(local->codec().decode(zl).data(), remote->codec().decode(zl).data()),
            1e-6f);

  for (double sigma : {0.9, 0.4, 0.05}) {
    Latent x = zl;
    for (std::size_t i = 0; i < x.size(); ++i) {
      x.data()[i] = static_cast<float>((1 - sigma) * x.data()[i] + sigma * std::sin(17.0 * i));
    }
    const Latent vl = lv->velocity(x, sigma, {});
    const Latent vr = rv->velocity(x, sigma, {});
    ASSERT_TRUE(same_shape(vl, vr));
    // σ travels as FP32 (contract); the rest is bit-exact.
    EXPECT_LE(max_abs_diff(vl.data(), vr.data()), 1e-5f) << "sigma " << sigma;
  }

  Image fg(32, 48, 1, 0.0f);
  for (int y = 4; y < 28; ++y) {
    for (int x = 6; x < 40; ++x) fg.at(y, x) = 1.0f;
  }
  EXPECT_EQ(max_abs_diff(local->predict_normals(im, fg, view_of(im)).data(),
                         remote->predict_normals(im, fg, view_of(im)).data()),
            0.0f);
}

TEST_F(Serve, SamplerRunRemoteEqualsInProcess) {
  // The goal of issue 8 at library level: HFS-SDEdit with the remote backend against the served
  // built-in models gives the in-process result (≤ 1e−5), with a mask and a two-view grid.
  const Image im = texture(32, 32, 0.5);
  SamplerInput in;
  in.image = im;
  in.reference = texture(32, 32, 1.5);
  Image mask(32, 32, 1, 0.0f);
  for (int y = 8; y < 28; ++y) {
    for (int x = 4; x < 24; ++x) mask.at(y, x) = 1.0f;
  }
  in.mask = mask;
  const std::unique_ptr<Backend> local = make_backend("builtin", {});
  BackendConfig rc = remote_config();
  rc.remote.client.binary = false;  // the JSON form must be just as exact
  const std::unique_ptr<Backend> remote = make_backend("remote", rc);
  SamplerOptions o = local->sampler_defaults();
  o.steps = 10;
  o.seed = 11;
  const SampleResult a = sample(local->codec(), *local->velocity_for(view_of(im)), in, o);
  const SampleResult b = sample(remote->codec(), *remote->velocity_for(view_of(im)), in, o);
  const float d = max_abs_diff(a.image.data(), b.image.data());
  std::printf("sampler run, JSON form: max |remote - in-process| = %g\n", d);
  EXPECT_LE(d, 1e-5f);
  // Not a vacuous comparison: the run changed the image.
  EXPECT_GT(max_abs_diff(a.image.data(), im.data()), 1e-2f);
}

TEST_F(Serve, ConcurrentRequestsGiveTheSerialResults) {
  const Image im = texture(32, 32, 0.0);
  const std::unique_ptr<Backend> remote = make_backend("remote", remote_config());
  const std::unique_ptr<VelocityModel> v1 = remote->velocity_for(view_of(im));
  // A second prior, concurrently, on the same connection.
  const std::unique_ptr<VelocityModel> v2 = remote->velocity_for(view_of(texture(32, 32, 3.0)));
  const Latent z = remote->codec().encode(im);
  std::vector<Latent> serial;
  for (int i = 0; i < 4; ++i) {
    const VelocityModel& m = i % 2 ? *v2 : *v1;
    serial.push_back(m.velocity(z, 0.2 + 0.15 * i, {}));
  }
  std::vector<Latent> parallel(4);
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      const VelocityModel& m = i % 2 ? *v2 : *v1;
      parallel[i] = m.velocity(z, 0.2 + 0.15 * i, {});
    });
  }
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < 4; ++i) EXPECT_EQ(parallel[i], serial[i]) << i;
}

TEST_F(Serve, ClientChecksTheDownsampleAndBadOptions) {
  BackendConfig rc = remote_config();
  rc.working_downsample = 2;
  try {
    (void)make_backend("remote", rc);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("downsample 1"), std::string::npos) << e.what();
  }
  rc.working_downsample = 1;
  rc.remote.names.velocity = "flux_velocity_typo";
  try {
    (void)make_backend("remote", rc);
    ADD_FAILURE() << "no error";
  } catch (const BackendError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown model 'flux_velocity_typo'"), std::string::npos)
        << e.what();
  }
  BackendConfig none;
  EXPECT_THROW((void)make_backend("remote", none), InputError);  // no endpoint
  RemoteClientOptions bad;
  bad.endpoint = "ftp://x";
  EXPECT_THROW((void)OipClient(bad), InputError);
}

// ---- The client against servers that misbehave.

struct FakeServer {
  explicit FakeServer(std::function<void(const httplib::Request&, httplib::Response&)> h) {
    http.Get(".*", h);
    http.Post(".*", h);
    port = http.bind_to_any_port("127.0.0.1");
    thread = std::thread([this] { http.listen_after_bind(); });
  }
  ~FakeServer() {
    // cpp-httplib ignores stop() until its accept loop runs.
    while (!http.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    http.stop();
    thread.join();
  }
  httplib::Server http;
  int port = 0;
  std::thread thread;
};

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const BackendError& e) {
    return e.what();
  }
  return "no error";
}

TEST(RemoteClient, ServerDownIsAClearErrorAfterTheRetries) {
  int port = 0;
  {
    FakeServer s([](const httplib::Request&, httplib::Response&) {});
    port = s.port;
  }  // closed: nothing listens there now
  RemoteClientOptions o;
  o.endpoint = "http://127.0.0.1:" + std::to_string(port);
  o.retries = 2;
  o.backoff_s = 0.01;
  o.connect_timeout_s = 1;
  const OipClient c(o);
  EXPECT_FALSE(c.ready());
  const std::string e = error_of([&] { (void)c.metadata("flux_velocity"); });
  EXPECT_NE(e.find(o.endpoint), std::string::npos) << e;
  EXPECT_NE(e.find("model 'flux_velocity'"), std::string::npos) << e;
  EXPECT_NE(e.find("3 attempt(s)"), std::string::npos) << e;
}

TEST(RemoteClient, SlowServerTimesOut) {
  std::atomic<int> calls{0};
  FakeServer s([&](const httplib::Request&, httplib::Response& res) {
    ++calls;
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    res.set_content("{}", "application/json");
  });
  RemoteClientOptions o;
  o.endpoint = "http://127.0.0.1:" + std::to_string(s.port);
  o.call_timeout_s = 0.2;
  o.retries = 1;
  o.backoff_s = 0.01;
  const OipClient c(o);
  oip::InferRequest r;
  const std::string e = error_of([&] { (void)c.infer("flux_velocity", r); });
  EXPECT_NE(e.find("call timeout"), std::string::npos) << e;
  EXPECT_NE(e.find("model 'flux_velocity'"), std::string::npos) << e;
  EXPECT_EQ(calls.load(), 2);  // the first attempt and one retry
}

TEST(RemoteClient, Http500IsReportedWithTheServerMessageAndNotRetried) {
  std::atomic<int> calls{0};
  FakeServer s([&](const httplib::Request&, httplib::Response& res) {
    ++calls;
    res.status = 500;
    res.set_content(oip::encode_error("CUDA out of memory"), "application/json");
  });
  RemoteClientOptions o;
  o.endpoint = "http://127.0.0.1:" + std::to_string(s.port);
  o.backoff_s = 0.01;
  const OipClient c(o);
  oip::InferRequest r;
  const std::string e = error_of([&] { (void)c.infer("normals", r); });
  EXPECT_NE(e.find("HTTP 500: CUDA out of memory"), std::string::npos) << e;
  EXPECT_NE(e.find("model 'normals'"), std::string::npos) << e;
  EXPECT_EQ(calls.load(), 1);
}

TEST(RemoteClient, RetriesA503AndSendsTheBearerToken) {
  std::atomic<int> calls{0};
  std::string auth;
  FakeServer s([&](const httplib::Request& req, httplib::Response& res) {
    auth = req.get_header_value("Authorization");
    if (++calls < 3) {
      res.status = 503;
      res.set_content(oip::encode_error("loading"), "application/json");
      return;
    }
    res.set_content(R"({"name":"m","inputs":[],"outputs":[]})", "application/json");
  });
  RemoteClientOptions o;
  o.endpoint = "http://127.0.0.1:" + std::to_string(s.port) + "/";
  o.backoff_s = 0.01;
  o.retries = 2;
  o.bearer_token = "s3cret";
  const OipClient c(o);
  EXPECT_EQ(c.metadata("m").name, "m");
  EXPECT_EQ(calls.load(), 3);
  EXPECT_EQ(auth, "Bearer s3cret");
}

// A FLUX-shaped stand-in (C = 16, f = 8, text model, K = 8C depth control) that records what
// the client sends: the FLUX-specific half of the client (packing with the control latent, ids,
// guidance, σ, text embeddings fetched once per prompt) checked against the contract.
struct FluxStandIn {
  FluxStandIn()
      : server([this](const httplib::Request& q, httplib::Response& a) { serve(q, a); }) {}

  static std::string metadata(const std::string& name) {
    using oip::DataType;
    oip::ModelMetadata m;
    m.name = name;
    m.platform = "pytorch";
    auto f = [](const char* n, std::vector<std::int64_t> s) {
      return oip::TensorMetadata{n, DataType::fp32, std::move(s), false};
    };
    if (name == "flux_vae_encode") {
      m.inputs = {f("image", {1, 3, -1, -1})};
      m.outputs = {f("latent", {1, 16, -1, -1})};
    } else if (name == "flux_vae_decode") {
      m.inputs = {f("latent", {1, 16, -1, -1})};
      m.outputs = {f("image", {1, 3, -1, -1})};
    } else if (name == "flux_text_encode") {
      m.inputs = {{"prompt", DataType::bytes, {1}, false}};
      m.outputs = {f("prompt_embeds", {1, -1, -1}), f("pooled_prompt_embeds", {1, -1})};
    } else if (name == "flux_velocity") {
      m.inputs = {f("hidden_states", {1, -1, 128}),
                  f("timestep", {1}),
                  f("guidance", {1}),
                  f("encoder_hidden_states", {1, -1, -1}),
                  f("pooled_projections", {1, -1}),
                  f("img_ids", {-1, 3}),
                  f("txt_ids", {-1, 3})};
      m.outputs = {f("velocity", {1, -1, 64})};
    } else {
      return "";
    }
    return oip::encode_metadata(m);  // no downsampling_factor: the client's default 8 applies
  }

  // The stand-in VAE: latent channel c at (y, x) = mean of the 8×8 block of image channel c % 3,
  // plus 0.01·c.
  static Latent encode(const Image& im) {
    Latent z(im.height() / 8, im.width() / 8, 16);
    for (int y = 0; y < z.height(); ++y) {
      for (int x = 0; x < z.width(); ++x) {
        for (int c = 0; c < 16; ++c) {
          double s = 0;
          for (int dy = 0; dy < 8; ++dy) {
            for (int dx = 0; dx < 8; ++dx) s += im.at(8 * y + dy, 8 * x + dx, c % 3);
          }
          z.at(y, x, c) = static_cast<float>(s / 64 + 0.01 * c);
        }
      }
    }
    return z;
  }

  void serve(const httplib::Request& q, httplib::Response& a) {
    std::lock_guard lock(mutex);
    const std::vector<std::string> parts = [&] {
      std::vector<std::string> p;
      std::string cur;
      for (char ch : q.path) {
        if (ch == '/') {
          if (!cur.empty()) p.push_back(cur);
          cur.clear();
        } else {
          cur += ch;
        }
      }
      if (!cur.empty()) p.push_back(cur);
      return p;
    }();
    const std::string model = parts.size() > 2 ? parts[2] : "";
    if (q.method == "GET") {
      const std::string m = metadata(model);
      a.status = m.empty() ? 404 : 200;
      a.set_content(m.empty() ? oip::encode_error("no model") : m, "application/json");
      return;
    }
    std::optional<std::size_t> n;
    if (q.has_header("Inference-Header-Content-Length")) {
      n = std::stoull(q.get_header_value("Inference-Header-Content-Length"));
    }
    const oip::InferRequest r = oip::decode_request(q.body, n);
    ++calls[model];
    oip::InferResponse out;
    out.model_name = model;
    if (model == "flux_vae_encode") {
      const oip::Tensor& t = r.inputs.at(0);
      const int h = static_cast<int>(t.shape[2]);
      const int w = static_cast<int>(t.shape[3]);
      const Latent z = encode(nchw_to_image(oip::to_float(t), h, w, 3, 2.0f, -1.0f));
      out.outputs.push_back(oip::fp32_tensor("latent", {1, 16, h / 8, w / 8}, latent_to_nchw(z)));
    } else if (model == "flux_text_encode") {
      last_prompt = r.inputs.at(0).strings.at(0);
      const std::vector<float> e(4 * 8, static_cast<float>(last_prompt.size()));
      const std::vector<float> p(6, 1.0f);
      out.outputs.push_back(oip::fp32_tensor("prompt_embeds", {1, 4, 8}, e));
      out.outputs.push_back(oip::fp32_tensor("pooled_prompt_embeds", {1, 6}, p));
    } else if (model == "flux_velocity") {
      last_velocity = r;
      const oip::Tensor& hs = *oip::find_tensor(r.inputs, "hidden_states");
      const std::vector<float> x = oip::to_float(hs);
      const std::int64_t tokens = hs.shape[1];
      std::vector<float> v(static_cast<std::size_t>(tokens) * 64);
      for (std::int64_t t = 0; t < tokens; ++t) {
        for (int k = 0; k < 64; ++k) v[t * 64 + k] = -x[t * 128 + k];
      }
      out.outputs.push_back(oip::fp32_tensor("velocity", {1, tokens, 64}, v));
    }
    std::vector<char> flags;
    for (const oip::Tensor& t : out.outputs) flags.push_back(oip::wants_binary(r, t.name));
    bool b[2] = {flags.size() > 0 && flags[0] != 0, flags.size() > 1 && flags[1] != 0};
    const oip::WireMessage w = oip::encode_response(out, std::span<const bool>(b, flags.size()));
    if (w.json_size) a.set_header("Inference-Header-Content-Length", std::to_string(*w.json_size));
    a.set_content(w.body, "application/octet-stream");
  }

  std::mutex mutex;
  std::map<std::string, int> calls;
  std::string last_prompt;
  oip::InferRequest last_velocity;
  FakeServer server;
};

TEST(RemoteClient, FluxContractPackingControlTextAndIds) {
  FluxStandIn flux;
  BackendConfig c;
  c.remote.client.endpoint = "http://127.0.0.1:" + std::to_string(flux.server.port);
  c.remote.names.normals.clear();  // this stand-in serves no normals
  const std::unique_ptr<Backend> b = make_backend("remote", c);
  EXPECT_EQ(b->codec().downsampling_factor(), 8);
  EXPECT_EQ(b->codec().channels(), 16);
  EXPECT_TRUE(b->takes_depth_control());
  // Not the builtin: the paper's sampler defaults.
  EXPECT_EQ(b->sampler_defaults().strength, SamplerOptions{}.strength);
  EXPECT_TRUE(b->sampler_defaults().time_shift);
  // No normals model named: the geometry step is refused with what to do.
  EXPECT_THROW(
      (void)b->predict_normals(Image(32, 48, 3), Image(32, 48, 1, 1.0f), view_of(Image(32, 48, 3))),
      InputError);
  const std::unique_ptr<VelocityModel> bv = b->velocity_for(view_of(Image(32, 48, 3)));

  Latent x(4, 6, 16);
  for (std::size_t i = 0; i < x.size(); ++i) x.data()[i] = std::sin(0.3f * static_cast<float>(i));
  Image depth(32, 48, 1);
  for (int y = 0; y < 32; ++y) {
    for (int xx = 0; xx < 48; ++xx) depth.at(y, xx) = static_cast<float>((y + xx) % 7) / 7.0f;
  }
  Conditioning cond;
  cond.prompt = "a cow";
  cond.depth = depth;
  const Latent v1 = bv->velocity(x, 0.75, cond);
  const Latent v2 = bv->velocity(x, 0.5, cond);
  // The stand-in returns −(the noisy half of hidden_states): unpacking inverts packing.
  for (std::size_t i = 0; i < x.size(); ++i) ASSERT_EQ(v2.data()[i], -x.data()[i]) << i;
  EXPECT_EQ(v1, v2);
  // Text and depth control computed once for the two steps.
  EXPECT_EQ(flux.calls["flux_text_encode"], 1);
  EXPECT_EQ(flux.calls["flux_vae_encode"], 1);
  EXPECT_EQ(flux.calls["flux_velocity"], 2);
  EXPECT_EQ(flux.last_prompt, "a cow");

  const oip::InferRequest& r = flux.last_velocity;
  auto in = [&](const char* n) -> const oip::Tensor& {
    const oip::Tensor* t = oip::find_tensor(r.inputs, n);
    if (t == nullptr) throw std::runtime_error(std::string("missing ") + n);
    return *t;
  };
  EXPECT_EQ(in("hidden_states").shape, (std::vector<std::int64_t>{1, 6, 128}));
  EXPECT_EQ(oip::to_float(in("timestep")), std::vector<float>{0.5f});
  EXPECT_EQ(oip::to_float(in("guidance")), std::vector<float>{10.0f});
  EXPECT_EQ(in("encoder_hidden_states").shape, (std::vector<std::int64_t>{1, 4, 8}));
  EXPECT_EQ(oip::to_float(in("encoder_hidden_states"))[0], 5.0f);
  EXPECT_EQ(in("pooled_projections").shape, (std::vector<std::int64_t>{1, 6}));
  EXPECT_EQ(in("txt_ids").shape, (std::vector<std::int64_t>{4, 3}));
  EXPECT_EQ(oip::to_float(in("img_ids")), image_ids(4, 6));
  // The control half of every token is the packed latent of the depth control image.
  const std::vector<float> ctl = pack_latent(FluxStandIn::encode(depth_control_image(depth)));
  const std::vector<float> hs = oip::to_float(in("hidden_states"));
  for (int t = 0; t < 6; ++t) {
    for (int k = 0; k < 64; ++k) ASSERT_FLOAT_EQ(hs[t * 128 + 64 + k], ctl[t * 64 + k]);
  }
  // No depth: refused, naming the model.
  Conditioning none;
  try {
    (void)bv->velocity(x, 0.5, none);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("depth"), std::string::npos) << e.what();
  }
}

TEST(RemoteClient, ServerRequiresItsToken) {
  ServeOptions so;
  so.bearer_token = "tok";
  const ModelServer s(so);
  EXPECT_EQ(s.handle("GET", "/v2/health/ready", "", std::nullopt, "").status, 401);
  EXPECT_EQ(s.handle("GET", "/v2/health/ready", "", std::nullopt, "Bearer tok").status, 200);
}

}  // namespace
}  // namespace e3d
