#include "serving/transport.hpp"

#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <httplib.h>

#include "core/error.hpp"
#include "serving/admission.hpp"
#include "serving/protocol.hpp"

namespace e3d {
namespace {

using Clock = std::chrono::steady_clock;

// I/O threads beyond the slots and queue places: they answer refusals and health checks while
// every admitted request holds a thread.
constexpr int kSpareIoThreads = 4;
// After a refusal sent before the body: how much of the body is still read and dropped, and for
// how long, before the connection is closed (see transport.hpp).
constexpr std::size_t kLingerBytes = std::size_t{64} << 20;
constexpr int kLingerMs = 2000;

int to_ms(double seconds) {
  return static_cast<int>(std::clamp(seconds * 1000.0, 1.0, 2'000'000'000.0));
}

// A connection's socket as cpp-httplib's Stream, with a read buffer (the request line is read one
// byte at a time) and a timeout on every wait for the socket.
class ConnectionStream final : public httplib::Stream {
 public:
  ConnectionStream(int fd, int timeout_ms) : fd_(fd), timeout_ms_(timeout_ms), buf_(64 * 1024) {}

  bool is_readable() const override { return begin_ < end_ || wait(POLLIN); }
  bool is_writable() const override { return wait(POLLOUT); }

  ssize_t read(char* ptr, size_t size) override {
    if (begin_ < end_) {
      const std::size_t n = std::min(size, end_ - begin_);
      std::copy_n(buf_.data() + begin_, n, ptr);
      begin_ += n;
      return static_cast<ssize_t>(n);
    }
    if (!wait(POLLIN)) return -1;
    if (size >= buf_.size()) return receive(ptr, size);
    const ssize_t n = receive(buf_.data(), buf_.size());
    if (n <= 0) return n;
    begin_ = 0;
    end_ = static_cast<std::size_t>(n);
    return read(ptr, size);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (!wait(POLLOUT)) return -1;
    ssize_t n = 0;
    do {
      n = ::send(fd_, ptr, size, MSG_NOSIGNAL);
    } while (n < 0 && errno == EINTR);
    return n;
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    address(::getpeername, ip, port);
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    address(::getsockname, ip, port);
  }
  socket_t socket() const override { return fd_; }

 private:
  bool wait(short events) const {
    pollfd p{fd_, events, 0};
    int r = 0;
    do {
      r = ::poll(&p, 1, timeout_ms_);
    } while (r < 0 && errno == EINTR);
    return r > 0;
  }

  ssize_t receive(char* ptr, std::size_t size) const {
    ssize_t n = 0;
    do {
      n = ::recv(fd_, ptr, size, 0);
    } while (n < 0 && errno == EINTR);
    return n;
  }

  template <class Getter>
  void address(Getter getter, std::string& ip, int& port) const {
    sockaddr_storage a{};
    socklen_t len = sizeof a;
    ip.clear();
    port = 0;
    if (getter(fd_, reinterpret_cast<sockaddr*>(&a), &len) != 0) return;
    char host[NI_MAXHOST];
    char serv[NI_MAXSERV];
    if (::getnameinfo(reinterpret_cast<sockaddr*>(&a), len, host, sizeof host, serv, sizeof serv,
                      NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
      ip = host;
      port = std::atoi(serv);
    }
  }

  int fd_;
  int timeout_ms_;
  std::vector<char> buf_;
  std::size_t begin_ = 0, end_ = 0;
};

// What the transport decided about one request from its headers.
struct Exchange {
  Clock::time_point arrived = Clock::now();
  int refusal = 0;  // 0: admitted; else the status sent without reading the body
  std::string message;
  int retry_after = 0;  // seconds, with a 503
  std::uint64_t announced_body = 0;
  std::unique_ptr<AdmissionGate::Ticket> ticket;  // admitted inference calls
};

bool is_inference(const httplib::Request& req) {
  const std::string& p = req.path;
  const std::string tail = "/infer";
  return req.method == "POST" && p.size() >= tail.size() &&
         p.compare(p.size() - tail.size(), tail.size(), tail) == 0;
}

void refuse(httplib::Response& res, const Exchange& ex) {
  res.status = ex.refusal;
  if (ex.retry_after > 0) res.set_header("Retry-After", std::to_string(ex.retry_after));
  res.set_content(oip::encode_error(ex.message), "application/json");
}

// cpp-httplib's server with its own connection handling (one request per connection, decisions
// from the headers, graceful close after a refusal): process_and_close_socket is the library's
// hook for that (its SSL server overrides it too).
class GatedServer final : public httplib::Server {
 public:
  using Admit = std::function<void(httplib::Request&, Exchange&)>;
  using Forget = std::function<void(const Exchange&)>;
  GatedServer(int io_timeout_ms, Admit admit, Forget forget)
      : io_timeout_ms_(io_timeout_ms), admit_(std::move(admit)), forget_(std::move(forget)) {}

 private:
  bool process_and_close_socket(socket_t sock) override;
  int io_timeout_ms_;
  Admit admit_;
  Forget forget_;
};

}  // namespace

struct ServeTransport::Impl {
  Impl(const TransportOptions& o, Handler h)
      : options(o),
        handler(std::move(h)),
        gate(o.threads, o.max_queue),
        http(
            to_ms(o.io_timeout_s), [this](httplib::Request& q, Exchange& ex) { admit(q, ex); },
            [this](const Exchange& ex) { forget(ex); }) {}

  // Decides from the headers (setup hook of cpp-httplib's request processing, called before
  // the body is read); a refused request's body headers are replaced by "Content-Length: 0", so
  // that cpp-httplib does not read it.
  void admit(httplib::Request& req, Exchange& ex) {
    {
      std::lock_guard lock(mutex);
      exchanges[&req] = &ex;
    }
    const std::string length = req.get_header_value("Content-Length");
    if (!length.empty()) {
      try {
        ex.announced_body = std::stoull(length);
      } catch (const std::exception&) {
        ex.refusal = 400;
        ex.message = "Content-Length '" + length + "' is not a byte count";
      }
    }
    if (ex.refusal != 0) {
      // set below
    } else if (req.get_header_value("Transfer-Encoding").find("chunked") != std::string::npos) {
      ex.refusal = 411;
      ex.message = "chunked requests are not supported; send Content-Length";
    } else if (ex.announced_body > options.max_request_bytes) {
      ex.refusal = 413;
      ex.message = "request body of " + std::to_string(ex.announced_body) +
                   " bytes exceeds the server's limit of " +
                   std::to_string(options.max_request_bytes) + " bytes (--max-request-mb)";
      ++too_large;
    } else if (is_inference(req)) {
      ex.ticket = gate.try_enter();
      if (!ex.ticket) {
        const AdmissionGate::Stats s = gate.stats();
        ex.refusal = 503;
        ex.retry_after = gate.retry_after_seconds();
        ex.message = "server busy: " + std::to_string(s.running) + " call(s) running and " +
                     std::to_string(s.waiting) + " waiting (--threads " + std::to_string(s.slots) +
                     ", --max-queue " + std::to_string(s.queue) + "); retry after " +
                     std::to_string(ex.retry_after) + " s";
      }
    }
    if (ex.refusal != 0) {
      req.headers.erase("Content-Length");
      req.headers.erase("Transfer-Encoding");
      req.headers.emplace("Content-Length", "0");
    }
  }

  Exchange* find(const httplib::Request& req) {
    std::lock_guard lock(mutex);
    const auto it = exchanges.find(&req);
    return it == exchanges.end() ? nullptr : it->second;
  }

  void forget(const Exchange& ex) {
    std::lock_guard lock(mutex);
    for (auto it = exchanges.begin(); it != exchanges.end(); ++it) {
      if (it->second == &ex) {
        exchanges.erase(it);
        return;
      }
    }
  }

  void serve(const httplib::Request& req, httplib::Response& res) {
    Exchange* ex = find(req);
    if (ex != nullptr && ex->refusal != 0) {
      refuse(res, *ex);
      return;
    }
    if (ex != nullptr && ex->ticket) {
      const auto deadline =
          ex->arrived + std::chrono::duration_cast<Clock::duration>(
                            std::chrono::duration<double>(options.request_timeout_s));
      if (!gate.wait_for_slot(*ex->ticket, deadline)) {
        ex->refusal = 503;
        ex->retry_after = gate.retry_after_seconds();
        ex->message = "no model slot became free within the request timeout of " +
                      std::to_string(options.request_timeout_s) +
                      " s (--request-timeout); retry after " + std::to_string(ex->retry_after) +
                      " s";
        ex->ticket.reset();
        refuse(res, *ex);
        return;
      }
      if (options.on_call_start) options.on_call_start(req.path);
      ++calls;
    }
    std::optional<std::size_t> json_size;
    const std::string header(oip::kHeaderLengthHeader);
    ServeReply r;
    if (req.has_header(header.c_str())) {
      try {
        json_size = static_cast<std::size_t>(std::stoull(req.get_header_value(header.c_str())));
      } catch (const std::exception&) {
        r = {400, oip::encode_error(header + " is not a byte count"), std::nullopt};
      }
    }
    if (r.body.empty()) {
      r = handler(req.method, req.path, req.body, json_size, req.get_header_value("Authorization"));
    }
    if (ex != nullptr) ex->ticket.reset();  // the slot is free before the answer is written
    res.status = r.status;
    if (r.json_size) {
      res.set_header(header.c_str(), std::to_string(*r.json_size));
      res.set_content(r.body, "application/octet-stream");
    } else {
      res.set_content(r.body, "application/json");
    }
  }

  const TransportOptions& options;
  Handler handler;
  AdmissionGate gate;
  GatedServer http;
  std::mutex mutex;
  std::unordered_map<const httplib::Request*, Exchange*> exchanges;
  std::atomic<std::int64_t> calls{0};
  std::atomic<std::int64_t> too_large{0};
  std::atomic<bool> run_entered{false};
  std::atomic<bool> run_exited{false};
  std::atomic<bool> stop_requested{false};
};

namespace {

// The answer has been sent; the client may still be writing the body it was told not to send.
// Shutting the write side sends FIN after the answer; reading what comes (dropped) until the
// client closes keeps the kernel from answering its data with a reset, which could destroy the
// answer before the client reads it.
void linger(int fd) {
  ::shutdown(fd, SHUT_WR);
  std::vector<char> scratch(64 * 1024);
  std::size_t dropped = 0;
  const auto end = Clock::now() + std::chrono::milliseconds(kLingerMs);
  while (dropped < kLingerBytes) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
    const ssize_t n = ::recv(fd, scratch.data(), scratch.size(), 0);
    if (n <= 0) break;
    dropped += static_cast<std::size_t>(n);
  }
}

bool GatedServer::process_and_close_socket(socket_t sock) {
  bool ok = false;
  Exchange ex;
  {
    ConnectionStream stream(sock, io_timeout_ms_);
    bool closed = false;
    ok = process_request(stream, /*close_connection=*/true, closed,
                         [&](httplib::Request& req) { admit_(req, ex); });
  }
  forget_(ex);
  ex.ticket.reset();
  if (ex.refusal != 0 && ex.announced_body > 0) linger(sock);
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  return ok;
}

}  // namespace

ServeTransport::ServeTransport(const TransportOptions& options, Handler handler) {
  if (options.threads < 1) throw InputError("serve: --threads must be ≥ 1");
  if (options.max_queue < 0) throw InputError("serve: --max-queue must be ≥ 0");
  if (!(options.request_timeout_s > 0.0) || !(options.io_timeout_s > 0.0)) {
    throw InputError("serve: --request-timeout and --io-timeout must be > 0 seconds");
  }
  impl_ = std::make_unique<Impl>(options, std::move(handler));
}

ServeTransport::~ServeTransport() = default;

int ServeTransport::bind() {
  httplib::Server& s = impl_->http;
  const TransportOptions& o = impl_->options;
  s.set_payload_max_length(o.max_request_bytes);  // a backstop: admit() refuses larger first
  s.set_tcp_nodelay(true);  // see client.cpp: no Nagle delay between headers and body
  const int io_threads = o.threads + o.max_queue + kSpareIoThreads;
  s.new_task_queue = [io_threads] {
    return new httplib::ThreadPool(static_cast<std::size_t>(io_threads));
  };
  s.Get(".*", [this](const httplib::Request& q, httplib::Response& a) { impl_->serve(q, a); });
  s.Post(".*", [this](const httplib::Request& q, httplib::Response& a) { impl_->serve(q, a); });
  s.Put(".*", [this](const httplib::Request& q, httplib::Response& a) { impl_->serve(q, a); });
  s.Delete(".*", [this](const httplib::Request& q, httplib::Response& a) { impl_->serve(q, a); });
  // A client that asked "Expect: 100-continue" gets a refusal instead of the go-ahead.
  s.set_expect_100_continue_handler([this](const httplib::Request& q, httplib::Response& a) {
    const Exchange* ex = impl_->find(q);
    if (ex == nullptr || ex->refusal == 0) return 100;
    refuse(a, *ex);
    return ex->refusal;
  });
  // cpp-httplib's own refusals (400 for a bad request line) come without a body; give them the
  // protocol's error body.
  s.set_error_handler([](const httplib::Request&, httplib::Response& res) {
    if (!res.body.empty()) return;
    const std::string msg = res.status == 413 ? "request body exceeds the server's limit"
                                              : "HTTP " + std::to_string(res.status);
    res.set_content(oip::encode_error(msg), "application/json");
  });
  s.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    res.status = 500;
    res.set_content(oip::encode_error("internal error"), "application/json");
  });
  // cpp-httplib (Debian's build: the value is compiled into its library) listens with a backlog
  // of 5; a burst of more connections than that overflows the SYN queue, and the clients whose
  // SYN was dropped wait for its retransmission, a full second (p99 of 1 s at 16 clients in
  // bench/serve_load.cpp). The sockets it creates are noted here, and the listening one gets
  // SOMAXCONN once bound (listen() again on a listening socket only changes its backlog).
  std::vector<int> sockets;
  s.set_socket_options([&sockets](socket_t sock) {
    httplib::default_socket_options(sock);
    sockets.push_back(sock);
  });
  int port = o.port;
  if (port == 0) {
    port = s.bind_to_any_port(o.host);
    if (port < 0) throw IoError("serve: cannot bind " + o.host + " to a free port");
  } else if (!s.bind_to_port(o.host, port)) {
    throw IoError("serve: cannot bind " + o.host + ":" + std::to_string(port) +
                  " (in use? try --port 0 for a free one)");
  }
  for (const int sock : sockets) {
    int listening = 0;
    socklen_t len = sizeof listening;
    if (::getsockopt(sock, SOL_SOCKET, SO_ACCEPTCONN, &listening, &len) == 0 && listening != 0) {
      (void)::listen(sock, SOMAXCONN);
    }
  }
  s.set_socket_options(httplib::default_socket_options);
  return port;
}

void ServeTransport::run() {
  impl_->run_entered = true;
  if (!impl_->stop_requested) impl_->http.listen_after_bind();
  impl_->run_exited = true;
}

void ServeTransport::stop() {
  // cpp-httplib's stop() does nothing before its accept loop is running; a stop() that comes
  // early (a signal during start-up) must still end run(), so wait for the loop, then stop it.
  impl_->stop_requested = true;
  while (impl_->run_entered && !impl_->run_exited) {
    if (impl_->http.is_running()) impl_->http.stop();
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

ServeStats ServeTransport::stats() const {
  const AdmissionGate::Stats g = impl_->gate.stats();
  ServeStats s;
  s.calls = impl_->calls;
  s.refused_busy = g.refused;
  s.timed_out = g.timed_out;
  s.too_large = impl_->too_large;
  s.mean_call_seconds = g.mean_call_seconds;
  return s;
}

}  // namespace e3d
