// The C++ remote backend (src/models/remote) against the Python GPU worker (deploy/flux-worker)
// serving its stand-in models: the client's codec, velocity and normals must give exactly the
// stand-ins' closed-form values (standin.py's docstring), which this test recomputes from the
// inputs. That checks both sides of the tensor contract at once: [0,1]↔[−1,1] image scaling,
// NCHW layout, 2×2 token packing, img_ids, the depth control latent, the text embeddings and σ.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "core/image.hpp"
#include "models/latent.hpp"
#include "models/remote/remote_backend.hpp"

extern char** environ;

namespace e3d {
namespace {

constexpr int kChannels = 16;
constexpr int kFactor = 8;

// A stand-in worker process on a free port; killed (SIGTERM, then reaped) on destruction.
class WorkerProcess {
 public:
  explicit WorkerProcess(std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {E3D_PYTHON3, "-B", E3D_FLUX_WORKER, "--stand-in",
                                     "--port",    "0",  "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    int fds[2];
    // Close-on-exec: a second worker must not inherit the first one's pipe (dup2 onto
    // stdout clears the flag for the child's own end).
    if (pipe2(fds, O_CLOEXEC) != 0) throw IoError("pipe failed");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_addclose(&actions, fds[0]);
    posix_spawn_file_actions_addclose(&actions, fds[1]);
    const int rc = posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fds[1]);
    out_ = fds[0];
    if (rc != 0) {
      pid_ = -1;
      stop();
      throw IoError("could not start " + std::string(E3D_PYTHON3));
    }
    try {
      port_ = read_port();
    } catch (...) {
      stop();  // a throwing constructor runs no destructor
      throw;
    }
  }
  ~WorkerProcess() { stop(); }
  WorkerProcess(const WorkerProcess&) = delete;
  WorkerProcess& operator=(const WorkerProcess&) = delete;

  [[nodiscard]] std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port_); }

 private:
  // The worker's first stdout line: "... listening on http://HOST:PORT (...)"; bounded wait.
  int read_port() {
    std::string line;
    while (line.find('\n') == std::string::npos) {
      pollfd p{out_, POLLIN, 0};
      if (poll(&p, 1, 30000) <= 0) throw IoError("the worker printed no address in 30 s");
      char buf[256];
      const ssize_t n = read(out_, buf, sizeof buf);
      if (n <= 0) throw IoError("the worker exited before listening: '" + line + "'");
      line.append(buf, static_cast<std::size_t>(n));
    }
    const std::string key = "listening on http://";
    const std::size_t at = line.find(key);
    const std::size_t colon = line.find(':', at + key.size());
    if (at == std::string::npos || colon == std::string::npos) {
      throw IoError("unexpected worker output: '" + line + "'");
    }
    return std::stoi(line.substr(colon + 1));
  }

  void stop() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
      pid_ = -1;
    }
    if (out_ >= 0) close(out_);
    out_ = -1;
  }

  pid_t pid_ = -1;
  int out_ = -1;
  int port_ = 0;
};

// standin.py: A[c][k] = cos(0.5 (c+1)(k+1)).
double mix(int c, int k) { return std::cos(0.5 * (c + 1) * (k + 1)); }

// The stand-in encoder on a [0,1] image (the client maps it to [−1,1]): latent(y, x, c).
Latent expected_latent(const Image& rgb) {
  Latent out(rgb.height() / kFactor, rgb.width() / kFactor, kChannels);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) {
      std::array<double, 3> box{};
      for (int dy = 0; dy < kFactor; ++dy) {
        for (int dx = 0; dx < kFactor; ++dx) {
          for (int k = 0; k < 3; ++k) {
            box[k] += 2.0 * rgb.at(y * kFactor + dy, x * kFactor + dx, k) - 1.0;
          }
        }
      }
      for (int c = 0; c < kChannels; ++c) {
        double z = 0.0;
        for (int k = 0; k < 3; ++k) z += mix(c, k) * box[k] / (kFactor * kFactor);
        out.at(y, x, c) = static_cast<float>((z - 0.1159) * 0.3611);
      }
    }
  }
  return out;
}

// Mean of the stand-in's prompt_embeds ([1,L,D]: row l = byte l / 255) plus the mean of its
// pooled embeddings ([1,P]: m (p+1)/P, m = mean byte / 255).
double text_terms(const std::string& prompt, int length, int pooled) {
  double sum = 0.0;
  for (std::size_t i = 0; i < prompt.size() && i < static_cast<std::size_t>(length); ++i) {
    sum += static_cast<unsigned char>(prompt[i]) / 255.0;
  }
  double all = 0.0;
  for (unsigned char ch : prompt) all += ch / 255.0;
  const double m = prompt.empty() ? 0.0 : all / static_cast<double>(prompt.size());
  return sum / length + m * (pooled + 1.0) / (2.0 * pooled);
}

Image test_image(int h, int w, double phase) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        im.at(y, x, c) =
            static_cast<float>(0.5 + 0.4 * std::sin(0.37 * x + 0.61 * y + 1.3 * c + phase));
      }
    }
  }
  return im;
}

RemoteParts connect(const WorkerProcess& worker, bool binary = true) {
  RemoteOptions options;
  options.client.endpoint = worker.endpoint();
  options.client.binary = binary;
  return make_remote_parts(options, RemoteExemplars{});
}

class RemoteWorkerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    try {
      worker_ = new WorkerProcess();
    } catch (const Error& e) {
      start_error_ = e.what();
    }
  }
  static void TearDownTestSuite() {
    delete worker_;
    worker_ = nullptr;
  }
  void SetUp() override { ASSERT_NE(worker_, nullptr) << "worker: " << start_error_; }
  static WorkerProcess* worker_;
  static std::string start_error_;
};
WorkerProcess* RemoteWorkerTest::worker_ = nullptr;
std::string RemoteWorkerTest::start_error_;

TEST_F(RemoteWorkerTest, CodecMatchesTheStandInVae) {
  const RemoteParts parts = connect(*worker_);
  EXPECT_EQ(parts.codec->channels(), 16);
  EXPECT_EQ(parts.codec->downsampling_factor(), 8);
  EXPECT_EQ(parts.velocity_platform, "elevate3d_standin");
  const Image rgb = test_image(16, 24, 0.0);
  const Latent z = parts.codec->encode(rgb);
  const Latent want = expected_latent(rgb);
  ASSERT_EQ(z.height(), 2);
  ASSERT_EQ(z.width(), 3);
  ASSERT_EQ(z.channels(), 16);
  for (std::size_t i = 0; i < z.size(); ++i) EXPECT_NEAR(z.data()[i], want.data()[i], 2e-6) << i;

  // decode(encode(x)) is the 8×8 block average (the stand-in decoder is A's pseudo-inverse).
  const Image back = parts.codec->decode(z);
  ASSERT_EQ(back.height(), 16);
  ASSERT_EQ(back.width(), 24);
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 24; ++x) {
      for (int c = 0; c < 3; ++c) {
        double mean = 0.0;
        for (int dy = 0; dy < 8; ++dy) {
          for (int dx = 0; dx < 8; ++dx) mean += rgb.at(y / 8 * 8 + dy, x / 8 * 8 + dx, c);
        }
        EXPECT_NEAR(back.at(y, x, c), mean / 64.0, 1e-5) << y << ' ' << x << ' ' << c;
      }
    }
  }
}

// The stand-in velocity: v = (x − x̂0)/σ, x̂0 = control latent + 0.01 i + 0.001 j + 1e−4 k +
// text terms + 0.01·guidance, with (i, j) the token of latent pixel (y, x) and k = c·4 + dy·2 + dx
// its index inside the token (diffusers' packing).
void expect_velocity(const Latent& v, const Latent& x, const Latent& control, double sigma,
                     double text) {
  ASSERT_EQ(v.height(), x.height());
  ASSERT_EQ(v.width(), x.width());
  ASSERT_EQ(v.channels(), x.channels());
  for (int y = 0; y < x.height(); ++y) {
    for (int col = 0; col < x.width(); ++col) {
      for (int c = 0; c < x.channels(); ++c) {
        const int k = c * 4 + (y % 2) * 2 + col % 2;
        const double x0 = control.at(y, col, c) + 0.01 * (y / 2) + 0.001 * (col / 2) + 1e-4 * k +
                          text + 0.01 * 10.0;
        const double want = (x.at(y, col, c) - x0) / sigma;
        EXPECT_NEAR(v.at(y, col, c), want, 2e-5 * std::max(1.0, std::abs(want)))
            << y << ' ' << col << ' ' << c;
      }
    }
  }
}

Latent test_latent(int h, int w) {
  Latent x(h, w, kChannels);
  for (int y = 0; y < h; ++y) {
    for (int col = 0; col < w; ++col) {
      for (int c = 0; c < kChannels; ++c) {
        x.at(y, col, c) = static_cast<float>(std::sin(1.7 * y + 0.9 * col + 0.3 * c));
      }
    }
  }
  return x;
}

Image test_depth(int h, int w) {
  Image d(h, w, 1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) d.at(y, x) = static_cast<float>((x + 2 * y) % 7) / 6.0f;
  }
  return d;
}

TEST_F(RemoteWorkerTest, VelocityPacksTokensIdsDepthAndPrompt) {
  const RemoteParts parts = connect(*worker_);
  const Latent x = test_latent(4, 6);
  Conditioning cond;
  cond.prompt = "Orthographic camera. A two-view image grid. A cow.";
  cond.depth = test_depth(32, 48);
  // The control latent: the disparity replicated to RGB, through the stand-in encoder.
  Image control_rgb(32, 48, 3);
  for (int y = 0; y < 32; ++y) {
    for (int col = 0; col < 48; ++col) {
      for (int c = 0; c < 3; ++c) control_rgb.at(y, col, c) = cond.depth->at(y, col);
    }
  }
  const Latent control = expected_latent(control_rgb);
  const double text = text_terms(cond.prompt, 512, 768);
  for (double sigma : {1.0, 0.55, 0.05}) {
    const Latent v = parts.velocity->velocity(x, sigma, cond);
    expect_velocity(v, x, control, sigma, text);
  }
  // A new prompt and a new depth image are picked up (the client caches both by content).
  cond.prompt = "";
  cond.depth = Image(32, 48, 1, 0.25f);
  const Latent v = parts.velocity->velocity(x, 0.5, cond);
  expect_velocity(v, x, expected_latent(Image(32, 48, 3, 0.25f)), 0.5, 0.0);
}

TEST_F(RemoteWorkerTest, VelocityWithoutDepthIsRefusedForADepthModel) {
  const RemoteParts parts = connect(*worker_);
  Conditioning cond;
  EXPECT_THROW((void)parts.velocity->velocity(test_latent(2, 2), 0.5, cond), InputError);
}

TEST_F(RemoteWorkerTest, NormalsFromTheStandInLuminanceRelief) {
  const RemoteParts parts = connect(*worker_);
  ASSERT_NE(parts.normals, nullptr);
  // Grey ramp brighter to the right (slope 0.05 per pixel): relief 8·Y, n ∝ (−0.4, 0, 1).
  const int h = 8;
  const int w = 10;
  Image rgb(h, w, 3);
  Image fg(h, w, 1, 1.0f);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) rgb.at(y, x, c) = 0.2f + 0.05f * x;
    }
  }
  const Image n = parts.normals->predict(rgb, fg);
  ASSERT_EQ(n.height(), h);
  ASSERT_EQ(n.width(), w);
  ASSERT_EQ(n.channels(), 3);
  const double norm = std::hypot(0.4, 1.0);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      EXPECT_NEAR(n.at(y, x, 0), -0.4 / norm, 1e-5);
      EXPECT_NEAR(n.at(y, x, 1), 0.0, 1e-5);
      EXPECT_NEAR(n.at(y, x, 2), 1.0 / norm, 1e-5);
    }
  }
  // Brighter downward: the surface faces up (y up, DESIGN.md section 2).
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) rgb.at(y, x, c) = 0.1f + 0.02f * y;
    }
  }
  const Image up = parts.normals->predict(rgb, fg);
  EXPECT_NEAR(up.at(4, 5, 1), 0.16 / std::hypot(0.16, 1.0), 1e-5);
  EXPECT_NEAR(up.at(4, 5, 0), 0.0, 1e-5);
}

TEST_F(RemoteWorkerTest, JsonTransportAndOtherTextShapes) {
  // Small text embeddings keep the JSON bodies small; the client reads L, D and P from the
  // served metadata, so the same code drives it.
  const WorkerProcess small({"--stand-in-text-shape", "6x5", "--stand-in-pooled", "4"});
  const RemoteParts json = connect(small, /*binary=*/false);
  const RemoteParts binary = connect(small, /*binary=*/true);
  const Image rgb = test_image(16, 16, 0.7);
  EXPECT_EQ(json.codec->encode(rgb), binary.codec->encode(rgb));
  const Latent x = test_latent(2, 2);
  Conditioning cond;
  cond.prompt = "cow";
  cond.depth = test_depth(16, 16);
  const Latent vj = json.velocity->velocity(x, 0.3, cond);
  EXPECT_EQ(vj, binary.velocity->velocity(x, 0.3, cond));
  Image control_rgb(16, 16, 3);
  for (int y = 0; y < 16; ++y) {
    for (int col = 0; col < 16; ++col) {
      for (int c = 0; c < 3; ++c) control_rgb.at(y, col, c) = cond.depth->at(y, col);
    }
  }
  expect_velocity(vj, x, expected_latent(control_rgb), 0.3, text_terms("cow", 6, 4));
}

TEST_F(RemoteWorkerTest, AMissingModelIsReportedByName) {
  RemoteOptions options;
  options.client.endpoint = worker_->endpoint();
  options.client.retries = 0;
  options.names.normals = "marigold_missing";
  try {
    (void)make_remote_parts(options, RemoteExemplars{});
    FAIL() << "expected BackendError";
  } catch (const BackendError& e) {
    EXPECT_NE(std::string(e.what()).find("marigold_missing"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace e3d
