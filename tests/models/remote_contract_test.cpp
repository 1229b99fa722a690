// The tensor contract helpers (models/remote/contract.hpp, issue 8): the FLUX token packing and
// ids as diffusers lays them out, the VAE scaling, NCHW, and the metadata check's messages.

#include <gtest/gtest.h>

#include <string>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "core/image.hpp"
#include "models/latent.hpp"
#include "models/remote/contract.hpp"
#include "serving/protocol.hpp"

namespace e3d {
namespace {

using namespace oip;

Latent ramp(int h, int w, int c) {
  Latent z(h, w, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int k = 0; k < c; ++k) z.at(y, x, k) = static_cast<float>(1000 * k + 10 * y + x);
    }
  }
  return z;
}

TEST(TensorContract, PackingFollowsDiffusersLayout) {
  // diffusers: view(B, C, h/2, 2, w/2, 2).permute(0, 2, 4, 1, 3, 5).reshape(B, N, 4C), so token
  // (i, j) element c·4 + dy·2 + dx = latent[c, 2i + dy, 2j + dx].
  const Latent z = ramp(4, 6, 16);
  const std::vector<float> t = pack_latent(z);
  ASSERT_EQ(t.size(), static_cast<std::size_t>(2 * 3 * 64));
  const int i = 1;
  const int j = 2;
  const float* tok = t.data() + (i * 3 + j) * 64;
  for (int c = 0; c < 16; ++c) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        EXPECT_EQ(tok[c * 4 + dy * 2 + dx], z.at(2 * i + dy, 2 * j + dx, c));
      }
    }
  }
  EXPECT_EQ(unpack_latent(t, 4, 6, 16), z);
  EXPECT_THROW((void)pack_latent(ramp(3, 4, 3)), InputError);
  EXPECT_THROW((void)unpack_latent(t, 4, 4, 16), InputError);
}

TEST(TensorContract, ImageIdsAndBack) {
  const std::vector<float> ids = image_ids(6, 8);  // 3 × 4 tokens
  ASSERT_EQ(ids.size(), 36u);
  // Token 6 = (1, 2).
  EXPECT_EQ(ids[6 * 3 + 0], 0.0f);
  EXPECT_EQ(ids[6 * 3 + 1], 1.0f);
  EXPECT_EQ(ids[6 * 3 + 2], 2.0f);
  EXPECT_EQ(latent_size_from_ids(ids, 12), (std::pair<int, int>{6, 8}));
  std::vector<float> shuffled = ids;
  std::swap(shuffled[3 * 3 + 2], shuffled[4 * 3 + 2]);
  EXPECT_THROW((void)latent_size_from_ids(shuffled, 12), InputError);
  EXPECT_THROW((void)latent_size_from_ids(ids, 11), InputError);
  EXPECT_EQ(text_ids(512).size(), 1536u);
}

TEST(TensorContract, VaeScalingAndNchw) {
  EXPECT_NEAR(vae_to_diffusion(0.1159f), 0.0f, 1e-7);
  EXPECT_NEAR(vae_to_diffusion(1.1159f), 0.3611f, 1e-6);
  EXPECT_NEAR(diffusion_to_vae(vae_to_diffusion(-2.5f)), -2.5f, 1e-6);
  Image im(2, 3, 3);
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 3; ++x) {
      for (int c = 0; c < 3; ++c) im.at(y, x, c) = 0.1f * (c * 6 + y * 3 + x) / 2.0f;
    }
  }
  const std::vector<float> n = image_to_nchw(im, 2.0f, -1.0f);
  // Planar: channel 1, row 1, column 2 is at 1·6 + 1·3 + 2.
  EXPECT_FLOAT_EQ(n[11], im.at(1, 2, 1) * 2.0f - 1.0f);
  const Image back = nchw_to_image(n, 2, 3, 3, 2.0f, -1.0f);
  for (std::size_t i = 0; i < im.data().size(); ++i) {
    EXPECT_NEAR(back.data()[i], im.data()[i], 1e-7);
  }
  const Latent z = ramp(2, 4, 5);
  EXPECT_EQ(nchw_to_latent(latent_to_nchw(z), 2, 4, 5), z);
  Image d(2, 2, 1, 0.25f);
  const Image ctl = depth_control_image(d);
  EXPECT_EQ(ctl.channels(), 3);
  EXPECT_EQ(ctl.at(1, 1, 2), 0.25f);
}

TEST(TensorContract, MetadataCheckNamesTheMismatch) {
  ModelMetadata m;
  m.name = "flux_velocity";
  m.inputs = contract_inputs(ModelRole::velocity);
  m.outputs = contract_outputs(ModelRole::velocity);
  EXPECT_NO_THROW(check_metadata(m, ModelRole::velocity, "here"));
  // A FLUX worker's velocity: everything required, K = 128.
  ModelMetadata flux = m;
  for (TensorMetadata& t : flux.inputs) t.optional = false;
  flux.inputs.resize(7);  // without the builtin exemplar inputs
  flux.inputs[0].shape = {1, -1, 128};
  EXPECT_NO_THROW(check_metadata(flux, ModelRole::velocity, "here"));
  auto message = [](const ModelMetadata& mm) {
    try {
      check_metadata(mm, ModelRole::velocity, "endpoint E, model 'flux_velocity'");
    } catch (const BackendError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ModelMetadata fp16 = m;
  fp16.inputs[1].datatype = DataType::fp16;
  EXPECT_NE(message(fp16).find("input 'timestep' is FP16, the contract wants FP32"),
            std::string::npos)
      << message(fp16);
  ModelMetadata extra = m;
  extra.inputs.push_back({"controlnet_cond", DataType::fp32, {1, -1}, false});
  EXPECT_NE(message(extra).find("requires input 'controlnet_cond'"), std::string::npos);
  extra.inputs.back().optional = true;  // an optional unknown input is fine: never sent
  EXPECT_EQ(message(extra), "no error");
  ModelMetadata no_out = m;
  no_out.outputs[0].name = "v";
  EXPECT_NE(message(no_out).find("no output 'velocity'"), std::string::npos);
  EXPECT_NE(message(no_out).find("endpoint E, model 'flux_velocity'"), std::string::npos);
  ModelMetadata rank = m;
  rank.inputs[0].shape = {-1, -1};
  EXPECT_NE(message(rank).find("rank 3"), std::string::npos);
}

}  // namespace
}  // namespace e3d
