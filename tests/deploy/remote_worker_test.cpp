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
#include "worker_process.hpp"

extern char** environ;

namespace e3d {
namespace {

using testing_worker::expected_latent;
using testing_worker::kChannels;
using testing_worker::WorkerProcess;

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

std::unique_ptr<RemoteModels> connect(const WorkerProcess& worker, bool binary = true,
                                      bool inline_text = false) {
  RemoteOptions options;
  options.client.endpoint = worker.endpoint();
  options.client.binary = binary;
  options.inline_prompt_embeddings = inline_text;
  return std::make_unique<RemoteModels>(options);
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
  const std::unique_ptr<RemoteModels> parts = connect(*worker_);
  EXPECT_EQ(parts->codec().channels(), 16);
  EXPECT_EQ(parts->codec().downsampling_factor(), 8);
  EXPECT_EQ(parts->velocity_platform(), "elevate3d_standin");
  const Image rgb = test_image(16, 24, 0.0);
  const Latent z = parts->codec().encode(rgb);
  const Latent want = expected_latent(rgb);
  ASSERT_EQ(z.height(), 2);
  ASSERT_EQ(z.width(), 3);
  ASSERT_EQ(z.channels(), 16);
  for (std::size_t i = 0; i < z.size(); ++i) EXPECT_NEAR(z.data()[i], want.data()[i], 2e-6) << i;

  // decode(encode(x)) is the 8×8 block average (the stand-in decoder is A's pseudo-inverse).
  const Image back = parts->codec().decode(z);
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
  const std::unique_ptr<RemoteModels> parts = connect(*worker_);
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
    const Latent v = parts->velocity({})->velocity(x, sigma, cond);
    expect_velocity(v, x, control, sigma, text);
  }
  // A new prompt and a new depth image are picked up (the client caches both by content).
  cond.prompt = "";
  cond.depth = Image(32, 48, 1, 0.25f);
  const Latent v = parts->velocity({})->velocity(x, 0.5, cond);
  expect_velocity(v, x, expected_latent(Image(32, 48, 3, 0.25f)), 0.5, 0.0);
}

TEST_F(RemoteWorkerTest, VelocityWithoutDepthIsRefusedForADepthModel) {
  const std::unique_ptr<RemoteModels> parts = connect(*worker_);
  Conditioning cond;
  EXPECT_THROW((void)parts->velocity({})->velocity(test_latent(2, 2), 0.5, cond), InputError);
}

TEST_F(RemoteWorkerTest, NormalsFromTheStandInLuminanceRelief) {
  const std::unique_ptr<RemoteModels> parts = connect(*worker_);
  ASSERT_NE(parts->normals(), nullptr);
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
  const Image n = parts->normals()->predict(rgb, fg);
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
  const Image up = parts->normals()->predict(rgb, fg);
  EXPECT_NEAR(up.at(4, 5, 1), 0.16 / std::hypot(0.16, 1.0), 1e-5);
  EXPECT_NEAR(up.at(4, 5, 0), 0.0, 1e-5);
}

TEST_F(RemoteWorkerTest, JsonTransportAndOtherTextShapes) {
  // Small text embeddings keep the JSON bodies small; the client reads L, D and P from the
  // served metadata, so the same code drives it.
  const WorkerProcess small({"--stand-in-text-shape", "6x5", "--stand-in-pooled", "4"});
  const std::unique_ptr<RemoteModels> json = connect(small, /*binary=*/false);
  const std::unique_ptr<RemoteModels> binary = connect(small, /*binary=*/true);
  const Image rgb = test_image(16, 16, 0.7);
  EXPECT_EQ(json->codec().encode(rgb), binary->codec().encode(rgb));
  const Latent x = test_latent(2, 2);
  Conditioning cond;
  cond.prompt = "cow";
  cond.depth = test_depth(16, 16);
  const Latent vj = json->velocity({})->velocity(x, 0.3, cond);
  EXPECT_EQ(vj, binary->velocity({})->velocity(x, 0.3, cond));
  Image control_rgb(16, 16, 3);
  for (int y = 0; y < 16; ++y) {
    for (int col = 0; col < 16; ++col) {
      for (int c = 0; c < 3; ++c) control_rgb.at(y, col, c) = cond.depth->at(y, col);
    }
  }
  expect_velocity(vj, x, expected_latent(control_rgb), 0.3, text_terms("cow", 6, 4));
}

// Issue 14: the worker keeps the prompt's embeddings; velocity calls name them by id. Same values
// as sending them inline, one text call, and a request 8 MiB smaller (FLUX's [1,512,4096] FP32).
TEST_F(RemoteWorkerTest, VelocityNamesThePromptById) {
  const std::unique_ptr<RemoteModels> by_id = connect(*worker_);
  const std::unique_ptr<RemoteModels> inline_text = connect(*worker_, true, /*inline_text=*/true);
  EXPECT_TRUE(by_id->uses_prompt_id());
  EXPECT_FALSE(inline_text->uses_prompt_id());
  const Latent x = test_latent(4, 6);
  Conditioning cond;
  cond.prompt = "A cow. Orthographic camera.";
  cond.depth = test_depth(32, 48);
  const std::unique_ptr<VelocityModel> a = by_id->velocity({});
  const std::unique_ptr<VelocityModel> b = inline_text->velocity({});
  for (double sigma : {0.9, 0.3})
    EXPECT_EQ(a->velocity(x, sigma, cond), b->velocity(x, sigma, cond));
  const RemoteCallStats sa = by_id->stats();
  const RemoteCallStats sb = inline_text->stats();
  EXPECT_EQ(sa.text_calls, 1);
  EXPECT_EQ(sa.velocity_calls, 2);
  EXPECT_EQ(sa.prompt_reencodes, 0);
  const std::int64_t embeddings = std::int64_t{512} * 4096 * 4 + 768 * 4 + 512 * 3 * 4;
  EXPECT_EQ(sb.request_bytes_last - sa.request_bytes_last, embeddings - (64 + 4));
}

// A worker that no longer holds the id (its cache evicted it) answers 410: the client encodes the
// prompt again, transparently, and the run goes on by id.
TEST_F(RemoteWorkerTest, AnEvictedPromptIsEncodedAgain) {
  const WorkerProcess small({"--prompt-cache", "1"});
  const std::unique_ptr<RemoteModels> m = connect(small);
  const std::unique_ptr<VelocityModel> v = m->velocity({});
  const std::unique_ptr<RemoteModels> ref = connect(small, true, /*inline_text=*/true);
  const std::unique_ptr<VelocityModel> r = ref->velocity({});
  const Latent x = test_latent(2, 2);
  Conditioning a, b;
  a.prompt = "first";
  b.prompt = "second";
  a.depth = b.depth = test_depth(16, 16);
  EXPECT_EQ(v->velocity(x, 0.5, a), r->velocity(x, 0.5, a));
  EXPECT_EQ(v->velocity(x, 0.5, b), r->velocity(x, 0.5, b));  // evicts "first"
  EXPECT_EQ(v->velocity(x, 0.5, a), r->velocity(x, 0.5, a));  // 410, encoded again
  const RemoteCallStats st = m->stats();
  EXPECT_EQ(st.prompt_reencodes, 1);
  EXPECT_EQ(st.text_calls, 3);
  EXPECT_TRUE(m->uses_prompt_id());
}

// A worker that never keeps the ids (a text model elsewhere; here a cache of size 0): after one
// re-encode the client sends the embeddings with every call, with the same values.
TEST_F(RemoteWorkerTest, AWorkerWithoutAPromptCacheGetsTheEmbeddings) {
  const WorkerProcess none({"--prompt-cache", "0"});
  const std::unique_ptr<RemoteModels> m = connect(none);
  const std::unique_ptr<RemoteModels> ref = connect(none, true, /*inline_text=*/true);
  const Latent x = test_latent(2, 2);
  Conditioning cond;
  cond.prompt = "cow";
  cond.depth = test_depth(16, 16);
  EXPECT_EQ(m->velocity({})->velocity(x, 0.5, cond), ref->velocity({})->velocity(x, 0.5, cond));
  EXPECT_EQ(m->velocity({})->velocity(x, 0.4, cond), ref->velocity({})->velocity(x, 0.4, cond));
  EXPECT_FALSE(m->uses_prompt_id());
  EXPECT_EQ(m->stats().prompt_reencodes, 1);
}

// Answers that break the contract are refused with the endpoint, the model and what is wrong.
TEST_F(RemoteWorkerTest, BadAnswersAreRefused) {
  for (const char* mode : {"shape", "dtype", "nan", "500"}) {
    const WorkerProcess faulty({"--fault", std::string("flux_velocity:0:") + mode});
    const std::unique_ptr<RemoteModels> m = connect(faulty);
    Conditioning cond;
    cond.depth = test_depth(16, 16);
    try {
      (void)m->velocity({})->velocity(test_latent(2, 2), 0.5, cond);
      ADD_FAILURE() << mode << ": no error";
    } catch (const BackendError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("flux_velocity"), std::string::npos) << what;
      EXPECT_NE(what.find(faulty.endpoint()), std::string::npos) << what;
      const char* needle = std::string(mode) == "shape"   ? "shape"
                           : std::string(mode) == "dtype" ? "INT32"
                           : std::string(mode) == "nan"   ? "non-finite"
                                                          : "500";
      EXPECT_NE(what.find(needle), std::string::npos) << mode << ": " << what;
    }
  }
}

TEST_F(RemoteWorkerTest, AMissingModelIsReportedByName) {
  RemoteOptions options;
  options.client.endpoint = worker_->endpoint();
  options.client.retries = 0;
  options.names.normals = "marigold_missing";
  try {
    (void)RemoteModels(options);
    FAIL() << "expected BackendError";
  } catch (const BackendError& e) {
    EXPECT_NE(std::string(e.what()).find("marigold_missing"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace e3d
