// `elevate3d serve` under load (issue 19): the bounded queue answers 503 with Retry-After before
// reading the body, the client honours Retry-After and then succeeds (and the wait's formula,
// RetryWait: Retry-After over backoff, jitter, cap), a call that waits past the request timeout
// gives up its place, an oversized request is answered 413 from its headers, and health checks
// answer while every slot is taken. The model calls are held in the server's on_call_start hook,
// so that "the queue is full" is a fact of the test, not of the machine's speed.

#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/error.hpp"
#include "serving/client.hpp"
#include "serving/protocol.hpp"
#include "models/remote/server.hpp"

namespace e3d {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Holds every model call in on_call_start until opened.
class Latch {
 public:
  void wait_open() {
    std::unique_lock lock(mutex_);
    ++waiting_;
    changed_.notify_all();
    changed_.wait(lock, [&] { return open_; });
  }
  void open() {
    std::lock_guard lock(mutex_);
    open_ = true;
    changed_.notify_all();
  }
  // Waits until `n` calls are held (bounded: a broken server must fail the test, not hang it).
  bool wait_held(int n) {
    std::unique_lock lock(mutex_);
    return changed_.wait_for(lock, std::chrono::seconds(60), [&] { return waiting_ >= n; });
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  int waiting_ = 0;
  bool open_ = false;
};

class ServeLoad : public ::testing::Test {
 protected:
  void start(ServeOptions o) {
    o.host = "127.0.0.1";
    o.port = 0;
    o.on_call_start = [this](std::string_view) { latch_.wait_open(); };
    server_ = std::make_unique<ModelServer>(o);
    port_ = server_->bind();
    thread_ = std::thread([this] { server_->run(); });
  }
  void TearDown() override {
    latch_.open();
    for (std::thread& t : clients_) t.join();
    if (server_) {
      server_->stop();
      thread_.join();
    }
  }
  std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port_); }

  RemoteClientOptions client_options(int retries) const {
    RemoteClientOptions o;
    o.endpoint = endpoint();
    o.retries = retries;
    o.backoff_s = 0.01;
    o.call_timeout_s = 60;
    return o;
  }

  // A normals call on an 8×8 image (microseconds of model time once released).
  static oip::InferRequest normals_request() {
    oip::InferRequest r;
    const std::vector<float> image(3 * 8 * 8, 0.5f);
    const std::vector<float> fg(8 * 8, 1.0f);
    r.inputs.push_back(oip::fp32_tensor("image", {1, 3, 8, 8}, image));
    r.inputs.push_back(oip::fp32_tensor("foreground", {1, 1, 8, 8}, fg));
    return r;
  }

  // Makes `request` to the normals model and expects the call to fail with HTTP `status` and a
  // message that contains `text`.
  static void expect_refused(const OipClient& client, const oip::InferRequest& request, int status,
                             const std::string& text) {
    try {
      (void)client.infer("normals", request);
      ADD_FAILURE() << "the call succeeded; expected HTTP " << status << " (" << text << ")";
    } catch (const RemoteStatusError& e) {
      EXPECT_EQ(e.status(), status);
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
  }

  // A call in a thread of its own, held by the latch once it has its slot.
  void background_call() {
    clients_.emplace_back([this] {
      const OipClient c(client_options(0));
      try {
        (void)c.infer("normals", normals_request());
      } catch (const std::exception& e) {
        ADD_FAILURE() << "background call: " << e.what();
      }
    });
  }

  // Sends a request's headers only (no body byte) and returns what the server answers before
  // it closes the connection.
  std::string headers_only(const std::string& path, std::size_t content_length) const {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port_));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    timeval tv{10, 0};  // a server that waits for the body fails the test instead of hanging it
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    std::string reply;
    if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
      const std::string head =
          "POST " + path + " HTTP/1.1\r\nHost: x\r\nContent-Type: " +
          "application/json\r\nContent-Length: " + std::to_string(content_length) + "\r\n\r\n";
      (void)::send(fd, head.data(), head.size(), MSG_NOSIGNAL);
      char buf[4096];
      ssize_t n = 0;
      while ((n = ::recv(fd, buf, sizeof buf, 0)) > 0) reply.append(buf, static_cast<size_t>(n));
    }
    ::close(fd);
    return reply;
  }

  Latch latch_;
  std::unique_ptr<ModelServer> server_;
  std::thread thread_;
  std::vector<std::thread> clients_;
  int port_ = 0;
};

TEST_F(ServeLoad, AFullQueueIsRefusedWith503BeforeTheBodyAndTheClientRetriesAfterIt) {
  ServeOptions o;
  o.threads = 1;
  o.max_queue = 0;
  start(o);
  background_call();
  ASSERT_TRUE(latch_.wait_held(1));

  // Slot taken, no queue: refused from the headers (the body is never sent), with Retry-After.
  const std::string reply = headers_only("/v2/models/normals/infer", 100'000);
  EXPECT_EQ(reply.rfind("HTTP/1.1 503", 0), 0u) << reply;
  EXPECT_NE(reply.find("Retry-After: 1\r\n"), std::string::npos) << reply;
  EXPECT_NE(reply.find("server busy: 1 call(s) running and 0 waiting"), std::string::npos) << reply;
  EXPECT_NE(reply.find("--max-queue 0"), std::string::npos) << reply;
  // Health and metadata are not queued.
  const OipClient probe(client_options(0));
  EXPECT_TRUE(probe.ready());
  EXPECT_EQ(probe.metadata("normals").name, "normals");

  // A client refused while the slot is held waits the Retry-After (1 s, not its 0.01 s backoff)
  // and succeeds once the slot is free.
  std::thread opener([this] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    latch_.open();
  });
  RemoteClientOptions co = client_options(3);
  co.retry_jitter = 0.0;
  const OipClient client(co);
  const auto t0 = Clock::now();
  const oip::InferResponse r = client.infer("normals", normals_request());
  const double waited = seconds_since(t0);
  opener.join();
  ASSERT_EQ(r.outputs.size(), 1u);
  EXPECT_EQ(r.outputs[0].shape, (std::vector<std::int64_t>{1, 3, 8, 8}));
  EXPECT_GE(waited, 1.0);  // the Retry-After of 1 s was honoured (no upper bound: no clock limits)
  const ServeStats s = server_->stats();
  EXPECT_EQ(s.refused_busy, 2);  // the headers-only request and the client's first attempt
  EXPECT_EQ(s.calls, 2);         // the background call and the client's retry
}

TEST_F(ServeLoad, TheClientGivesUpAfterItsRetriesWithTheServersMessage) {
  ServeOptions o;
  o.threads = 1;
  o.max_queue = 0;
  start(o);
  background_call();
  ASSERT_TRUE(latch_.wait_held(1));
  RemoteClientOptions co = client_options(1);
  co.max_retry_wait_s = 0.05;  // the cap applies to Retry-After too
  const OipClient client(co);
  expect_refused(client, normals_request(), 503, "server busy");
  // One retry was made (the cap's arithmetic is RetryWait's test below: no clock in tests).
  EXPECT_EQ(server_->stats().refused_busy, 2);
}

TEST_F(ServeLoad, ACallThatWaitsPastTheRequestTimeoutGivesUpItsPlace) {
  ServeOptions o;
  o.threads = 1;
  o.max_queue = 1;
  o.request_timeout_s = 0.3;
  start(o);
  background_call();
  ASSERT_TRUE(latch_.wait_held(1));
  const OipClient client(client_options(0));
  const auto t0 = Clock::now();
  expect_refused(client, normals_request(), 503, "request timeout of 0.3");
  const double waited = seconds_since(t0);
  EXPECT_GE(waited, 0.29);  // it waited its timeout (no upper bound: no clock limits in tests)
  const ServeStats s = server_->stats();
  EXPECT_EQ(s.timed_out, 1);
  EXPECT_EQ(s.refused_busy, 0);  // it was admitted to the queue, then timed out there
}

TEST_F(ServeLoad, AnOversizedRequestIsAnswered413FromItsHeaders) {
  ServeOptions o;
  o.max_request_bytes = 64 * 1024;
  start(o);
  latch_.open();
  // Announced far beyond the limit, not one body byte sent: answered at once.
  const std::string reply = headers_only("/v2/models/normals/infer", 1'000'000'000'000);
  EXPECT_EQ(reply.rfind("HTTP/1.1 413", 0), 0u) << reply;
  EXPECT_NE(reply.find("request body of 1000000000000 bytes exceeds the server's limit of 65536"),
            std::string::npos)
      << reply;
  // A client that writes its whole (oversized) body before reading still gets the answer, not a
  // reset connection, and the server keeps serving.
  const OipClient client(client_options(0));
  oip::InferRequest big;
  const std::vector<float> image(3 * 128 * 128, 0.5f);
  const std::vector<float> fg(128 * 128, 1.0f);
  big.inputs.push_back(oip::fp32_tensor("image", {1, 3, 128, 128}, image));
  big.inputs.push_back(oip::fp32_tensor("foreground", {1, 1, 128, 128}, fg));
  expect_refused(client, big, 413, "exceeds the server's limit of 65536");
  EXPECT_EQ(client.infer("normals", normals_request()).outputs.size(), 1u);
  EXPECT_EQ(server_->stats().too_large, 2);
}

TEST(RetryWait, RetryAfterFirstThenDoublingBackoffStretchedByJitterAndCapped) {
  RemoteClientOptions o;
  o.backoff_s = 0.5;
  o.retry_jitter = 0.5;
  o.max_retry_wait_s = 60;
  // No Retry-After: 0.5, 1, 2, 4 s for retries 1..4, at the low end of the jitter (u = 0).
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 1, -1.0, 0.0), 0.5);
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 2, -1.0, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 4, -1.0, 0.0), 4.0);
  // The server's Retry-After replaces the backoff, whatever the retry's number.
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 4, 3.0, 0.0), 3.0);
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 1, 0.0, 0.9), 0.0);  // "Retry-After: 0": at once
  // Jitter stretches by 1 + 0.5 u: clients refused together spread over [3, 4.5) s.
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 1, 3.0, 0.5), 3.75);
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 2, -1.0, 0.99), 1.0 * 1.495);
  // The cap applies after the jitter, to a Retry-After too.
  o.max_retry_wait_s = 3.5;
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 1, 3.0, 0.99), 3.5);
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 1, 120.0, 0.0), 3.5);
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 10, -1.0, 0.0), 3.5);
  o.retry_jitter = 0.0;
  EXPECT_DOUBLE_EQ(retry_wait_seconds(o, 1, 2.0, 0.99), 2.0);
}

TEST(ServeOptions, BadQueueSettingsAreRefused) {
  ServeOptions o;
  o.max_queue = -1;
  EXPECT_THROW(ModelServer{o}, InputError);
  o.max_queue = 0;
  o.request_timeout_s = 0.0;
  EXPECT_THROW(ModelServer{o}, InputError);
}

}  // namespace
}  // namespace e3d
