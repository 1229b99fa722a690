#include "models/remote/contract.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace e3d {

namespace {

using oip::DataType;
using oip::TensorMetadata;

TensorMetadata fp32(const char* name, std::vector<std::int64_t> shape, bool optional = false) {
  return {name, DataType::fp32, std::move(shape), optional};
}

// Inputs the client knows how to produce for each role.
bool client_can_send(ModelRole role, const std::string& name) {
  using namespace contract;
  switch (role) {
    case ModelRole::vae_encode:
      return name == kImage;
    case ModelRole::vae_decode:
      return name == kLatent;
    case ModelRole::text_encode:
      return name == kPrompt;
    case ModelRole::velocity:
      for (const char* n :
           {kHiddenStates, kTimestep, kGuidance, kEncoderHiddenStates, kPooledProjections, kImgIds,
            kTxtIds, kExemplar, kSelfExemplar, kPromptId}) {
        if (name == n) return true;
      }
      return false;
    case ModelRole::normals:
      return name == kImage || name == kForeground;
  }
  return false;
}

}  // namespace

std::vector<oip::TensorMetadata> contract_inputs(ModelRole role) {
  using namespace contract;
  switch (role) {
    case ModelRole::vae_encode:
      return {fp32(kImage, {1, 3, -1, -1})};
    case ModelRole::vae_decode:
      return {fp32(kLatent, {1, -1, -1, -1})};
    case ModelRole::text_encode:
      return {{kPrompt, DataType::bytes, {1}, false}};
    case ModelRole::velocity:
      return {fp32(kHiddenStates, {1, -1, -1}),
              fp32(kTimestep, {1}),
              fp32(kGuidance, {1}, true),
              fp32(kEncoderHiddenStates, {1, -1, -1}, true),
              fp32(kPooledProjections, {1, -1}, true),
              fp32(kImgIds, {-1, 3}),
              fp32(kTxtIds, {-1, 3}, true),
              fp32(kExemplar, {-1, 3, -1, -1}, true),
              fp32(kSelfExemplar, {1, 3, -1, -1}, true),
              {kPromptId, DataType::bytes, {1}, true}};
    case ModelRole::normals:
      return {fp32(kImage, {1, 3, -1, -1}), fp32(kForeground, {1, 1, -1, -1})};
  }
  return {};
}

std::vector<oip::TensorMetadata> contract_outputs(ModelRole role) {
  using namespace contract;
  switch (role) {
    case ModelRole::vae_encode:
      return {fp32(kLatent, {1, -1, -1, -1})};
    case ModelRole::vae_decode:
      return {fp32(kImage, {1, 3, -1, -1})};
    case ModelRole::text_encode:
      return {fp32(kPromptEmbeds, {1, -1, -1}), fp32(kPooledEmbeds, {1, -1})};
    case ModelRole::velocity:
      return {fp32(kVelocity, {1, -1, -1})};
    case ModelRole::normals:
      return {fp32(kNormals, {1, 3, -1, -1})};
  }
  return {};
}

void check_metadata(const oip::ModelMetadata& metadata, ModelRole role, const std::string& where) {
  auto find = [](const std::vector<TensorMetadata>& list, const std::string& name) {
    return std::find_if(list.begin(), list.end(),
                        [&](const TensorMetadata& t) { return t.name == name; });
  };
  auto compare = [&](const TensorMetadata& want, const TensorMetadata& got, const char* kind) {
    if (got.datatype != want.datatype) {
      throw BackendError(where + ": " + kind + " '" + got.name + "' is " +
                         std::string(oip::datatype_name(got.datatype)) + ", the contract wants " +
                         std::string(oip::datatype_name(want.datatype)) +
                         " (src/models/remote/contract.hpp)");
    }
    if (got.shape.size() != want.shape.size()) {
      throw BackendError(where + ": " + kind + " '" + got.name + "' has shape " +
                         oip::shape_text(got.shape) + ", the contract wants rank " +
                         std::to_string(want.shape.size()) + " " + oip::shape_text(want.shape));
    }
    for (std::size_t i = 0; i < want.shape.size(); ++i) {
      if (want.shape[i] != -1 && got.shape[i] != -1 && want.shape[i] != got.shape[i]) {
        throw BackendError(where + ": " + kind + " '" + got.name + "' has shape " +
                           oip::shape_text(got.shape) + ", the contract wants " +
                           oip::shape_text(want.shape));
      }
    }
  };
  const std::vector<TensorMetadata> outs = contract_outputs(role);
  for (const TensorMetadata& want : outs) {
    auto it = find(metadata.outputs, want.name);
    if (it == metadata.outputs.end()) {
      throw BackendError(where + ": the model has no output '" + want.name +
                         "' (the contract of src/models/remote/contract.hpp)");
    }
    compare(want, *it, "output");
  }
  const std::vector<TensorMetadata> ins = contract_inputs(role);
  for (const TensorMetadata& got : metadata.inputs) {
    auto it = find(ins, got.name);
    if (it == ins.end() || !client_can_send(role, got.name)) {
      if (got.optional) continue;
      throw BackendError(where + ": the model requires input '" + got.name +
                         "', which is not in the contract (src/models/remote/contract.hpp)");
    }
    compare(*it, got, "input");
  }
  // The inputs without which no call makes sense must be declared.
  for (const TensorMetadata& want : ins) {
    if (want.optional) continue;
    if (role == ModelRole::velocity && want.name == contract::kImgIds) continue;
    if (find(metadata.inputs, want.name) == metadata.inputs.end()) {
      throw BackendError(where + ": the model does not declare input '" + want.name + "'");
    }
  }
}

std::vector<float> image_to_nchw(const Image& image, float scale, float offset) {
  const int h = image.height();
  const int w = image.width();
  const int c = image.channels();
  std::vector<float> out(static_cast<std::size_t>(h) * w * c);
  const std::size_t plane = static_cast<std::size_t>(h) * w;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float* p = image.pixel(y, x);
      const std::size_t i = static_cast<std::size_t>(y) * w + x;
      for (int k = 0; k < c; ++k) out[k * plane + i] = p[k] * scale + offset;
    }
  }
  return out;
}

Image nchw_to_image(std::span<const float> data, int height, int width, int channels, float scale,
                    float offset) {
  const std::size_t plane = static_cast<std::size_t>(height) * width;
  if (data.size() != plane * channels) {
    throw InputError("NCHW data of " + std::to_string(data.size()) + " values for " +
                     std::to_string(channels) + "×" + std::to_string(height) + "×" +
                     std::to_string(width));
  }
  Image out(height, width, channels);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      float* p = out.pixel(y, x);
      const std::size_t i = static_cast<std::size_t>(y) * width + x;
      for (int k = 0; k < channels; ++k) p[k] = (data[k * plane + i] - offset) / scale;
    }
  }
  return out;
}

std::vector<float> latent_to_nchw(const Latent& latent) {
  const int h = latent.height();
  const int w = latent.width();
  const int c = latent.channels();
  const std::size_t plane = static_cast<std::size_t>(h) * w;
  std::vector<float> out(plane * c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float* p = latent.pixel(y, x);
      const std::size_t i = static_cast<std::size_t>(y) * w + x;
      for (int k = 0; k < c; ++k) out[k * plane + i] = p[k];
    }
  }
  return out;
}

Latent nchw_to_latent(std::span<const float> data, int height, int width, int channels) {
  const std::size_t plane = static_cast<std::size_t>(height) * width;
  if (data.size() != plane * channels) {
    throw InputError("NCHW latent of " + std::to_string(data.size()) + " values for " +
                     std::to_string(channels) + "×" + std::to_string(height) + "×" +
                     std::to_string(width));
  }
  Latent out(height, width, channels);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      float* p = out.pixel(y, x);
      const std::size_t i = static_cast<std::size_t>(y) * width + x;
      for (int k = 0; k < channels; ++k) p[k] = data[k * plane + i];
    }
  }
  return out;
}

std::vector<float> pack_latent(const Latent& latent) {
  const int h = latent.height();
  const int w = latent.width();
  const int c = latent.channels();
  if (h % 2 != 0 || w % 2 != 0) {
    throw InputError("FLUX packing needs an even latent size, got " + std::to_string(w) + "×" +
                     std::to_string(h) + " (make the image a multiple of twice the codec factor)");
  }
  const int th = h / 2;
  const int tw = w / 2;
  const std::size_t k = 4 * static_cast<std::size_t>(c);
  std::vector<float> out(static_cast<std::size_t>(th) * tw * k);
  for (int i = 0; i < th; ++i) {
    for (int j = 0; j < tw; ++j) {
      float* t = out.data() + (static_cast<std::size_t>(i) * tw + j) * k;
      for (int ch = 0; ch < c; ++ch) {
        for (int dy = 0; dy < 2; ++dy) {
          for (int dx = 0; dx < 2; ++dx)
            t[ch * 4 + dy * 2 + dx] = latent.at(2 * i + dy, 2 * j + dx, ch);
        }
      }
    }
  }
  return out;
}

Latent unpack_latent(std::span<const float> tokens, int height, int width, int channels) {
  if (height % 2 != 0 || width % 2 != 0 || height < 2 || width < 2 || channels < 1) {
    throw InputError("unpack_latent: bad latent size " + std::to_string(width) + "×" +
                     std::to_string(height) + "×" + std::to_string(channels));
  }
  const int th = height / 2;
  const int tw = width / 2;
  const std::size_t k = 4 * static_cast<std::size_t>(channels);
  if (tokens.size() != static_cast<std::size_t>(th) * tw * k) {
    throw InputError("unpack_latent: " + std::to_string(tokens.size()) + " values for " +
                     std::to_string(th * tw) + " tokens of " + std::to_string(k));
  }
  Latent out(height, width, channels);
  for (int i = 0; i < th; ++i) {
    for (int j = 0; j < tw; ++j) {
      const float* t = tokens.data() + (static_cast<std::size_t>(i) * tw + j) * k;
      for (int ch = 0; ch < channels; ++ch) {
        for (int dy = 0; dy < 2; ++dy) {
          for (int dx = 0; dx < 2; ++dx)
            out.at(2 * i + dy, 2 * j + dx, ch) = t[ch * 4 + dy * 2 + dx];
        }
      }
    }
  }
  return out;
}

std::vector<float> image_ids(int height, int width) {
  const int th = height / 2;
  const int tw = width / 2;
  std::vector<float> ids(static_cast<std::size_t>(th) * tw * 3, 0.0f);
  for (int i = 0; i < th; ++i) {
    for (int j = 0; j < tw; ++j) {
      float* p = ids.data() + (static_cast<std::size_t>(i) * tw + j) * 3;
      p[1] = static_cast<float>(i);
      p[2] = static_cast<float>(j);
    }
  }
  return ids;
}

std::vector<float> text_ids(int length) {
  return std::vector<float>(static_cast<std::size_t>(std::max(length, 0)) * 3, 0.0f);
}

std::pair<int, int> latent_size_from_ids(std::span<const float> ids, std::size_t tokens) {
  if (tokens == 0 || ids.size() != tokens * 3) {
    throw InputError("img_ids must be [N, 3] with N the token count of hidden_states (" +
                     std::to_string(tokens) + ")");
  }
  float mi = 0.0f;
  float mj = 0.0f;
  for (std::size_t t = 0; t < tokens; ++t) {
    mi = std::max(mi, ids[t * 3 + 1]);
    mj = std::max(mj, ids[t * 3 + 2]);
  }
  const auto th = static_cast<std::size_t>(mi) + 1;
  const auto tw = static_cast<std::size_t>(mj) + 1;
  if (th * tw != tokens || th > 65536 || tw > 65536) {
    throw InputError("img_ids do not describe a grid of " + std::to_string(tokens) + " tokens");
  }
  for (std::size_t i = 0; i < th; ++i) {
    for (std::size_t j = 0; j < tw; ++j) {
      const float* p = ids.data() + (i * tw + j) * 3;
      if (p[1] != static_cast<float>(i) || p[2] != static_cast<float>(j)) {
        throw InputError("img_ids are not (0, i, j) in row-major token order");
      }
    }
  }
  return {static_cast<int>(2 * th), static_cast<int>(2 * tw)};
}

float vae_to_diffusion(float z) {
  return static_cast<float>((static_cast<double>(z) - kFluxVaeShift) * kFluxVaeScale);
}

float diffusion_to_vae(float z) {
  return static_cast<float>(static_cast<double>(z) / kFluxVaeScale + kFluxVaeShift);
}

Image depth_control_image(const Image& disparity) {
  if (disparity.channels() != 1) throw InputError("depth control: disparity must be H×W×1");
  Image out(disparity.height(), disparity.width(), 3);
  for (int y = 0; y < disparity.height(); ++y) {
    for (int x = 0; x < disparity.width(); ++x) {
      const float d = std::clamp(disparity.at(y, x), 0.0f, 1.0f);
      for (int k = 0; k < 3; ++k) out.at(y, x, k) = d;
    }
  }
  return out;
}

}  // namespace e3d
