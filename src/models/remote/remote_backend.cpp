#include "models/remote/remote_backend.hpp"

#include <algorithm>
#include <cstring>
#include <mutex>
#include <utility>

#include "core/error.hpp"

namespace e3d {

namespace {

using oip::InferRequest;
using oip::InferResponse;
using oip::ModelMetadata;
using oip::Tensor;

const oip::TensorMetadata* declared(const ModelMetadata& m, const char* name) {
  for (const oip::TensorMetadata& t : m.inputs) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

// The output `name` of a response, with the expected rank; BackendError otherwise.
const Tensor& output(const InferResponse& r, const char* name, std::size_t rank,
                     const std::string& where) {
  const Tensor* t = oip::find_tensor(r.outputs, name);
  if (t == nullptr) throw BackendError(where + ": the response has no output '" + name + "'");
  if (t->shape.size() != rank || t->datatype == oip::DataType::bytes) {
    throw BackendError(where + ": output '" + std::string(name) + "' has shape " +
                       oip::shape_text(t->shape) + " (" +
                       std::string(oip::datatype_name(t->datatype)) +
                       "), the contract wants rank " + std::to_string(rank) + " FP32");
  }
  return *t;
}

InferRequest request_for(std::vector<Tensor> inputs, std::vector<const char*> outputs) {
  InferRequest r;
  r.inputs = std::move(inputs);
  for (const char* o : outputs) r.outputs.push_back({o, false});
  return r;
}

std::uint64_t content_hash(std::span<const float> data, int h, int w) {
  std::uint64_t x = 1469598103934665603ull ^ (static_cast<std::uint64_t>(h) << 32) ^
                    static_cast<std::uint64_t>(w);
  for (float f : data) {
    std::uint32_t u;
    std::memcpy(&u, &f, 4);
    x = (x ^ u) * 1099511628211ull;
  }
  return x;
}

struct Session {
  std::shared_ptr<const OipClient> client;
  RemoteOptions options;
  ModelMetadata encode_meta, decode_meta, velocity_meta, normals_meta;
  std::optional<ModelMetadata> text_meta;
  int factor = 8;
  int channels = 16;
};

class RemoteCodec final : public LatentCodec {
 public:
  explicit RemoteCodec(std::shared_ptr<const Session> s) : s_(std::move(s)) {}

  Latent encode(const Image& rgb) const override {
    const std::string& model = s_->options.names.vae_encode;
    if (rgb.channels() != 3) throw InputError("remote codec: encode takes an H×W×3 image");
    const int f = s_->factor;
    if (rgb.height() % f != 0 || rgb.width() % f != 0) {
      throw InputError("remote codec: image " + std::to_string(rgb.width()) + "×" +
                       std::to_string(rgb.height()) + " is not a multiple of the factor " +
                       std::to_string(f));
    }
    // Contract: the encoder takes [−1, 1].
    const std::vector<float> x = image_to_nchw(rgb, 2.0f, -1.0f);
    const InferResponse r = s_->client->infer(
        model,
        request_for({oip::fp32_tensor(contract::kImage, {1, 3, rgb.height(), rgb.width()}, x)},
                    {contract::kLatent}));
    const std::string where = s_->client->where(model);
    const Tensor& t = output(r, contract::kLatent, 4, where);
    const std::int64_t h = rgb.height() / f;
    const std::int64_t w = rgb.width() / f;
    if (t.shape[0] != 1 || t.shape[1] != s_->channels || t.shape[2] != h || t.shape[3] != w) {
      throw BackendError(where + ": latent of shape " + oip::shape_text(t.shape) + " for a " +
                         std::to_string(rgb.width()) + "×" + std::to_string(rgb.height()) +
                         " image; expected [1, " + std::to_string(s_->channels) + ", " +
                         std::to_string(h) + ", " + std::to_string(w) + "]");
    }
    return nchw_to_latent(oip::to_float(t), static_cast<int>(h), static_cast<int>(w), s_->channels);
  }

  Image decode(const Latent& latent) const override {
    const std::string& model = s_->options.names.vae_decode;
    if (latent.channels() != s_->channels) {
      throw InputError("remote codec: latent has " + std::to_string(latent.channels()) +
                       " channels, the served codec " + std::to_string(s_->channels));
    }
    const InferResponse r = s_->client->infer(
        model,
        request_for({oip::fp32_tensor(contract::kLatent,
                                      {1, latent.channels(), latent.height(), latent.width()},
                                      latent_to_nchw(latent))},
                    {contract::kImage}));
    const std::string where = s_->client->where(model);
    const Tensor& t = output(r, contract::kImage, 4, where);
    const std::int64_t h = static_cast<std::int64_t>(latent.height()) * s_->factor;
    const std::int64_t w = static_cast<std::int64_t>(latent.width()) * s_->factor;
    if (t.shape[0] != 1 || t.shape[1] != 3 || t.shape[2] != h || t.shape[3] != w) {
      throw BackendError(where + ": image of shape " + oip::shape_text(t.shape) +
                         "; expected [1, 3, " + std::to_string(h) + ", " + std::to_string(w) + "]");
    }
    Image im =
        nchw_to_image(oip::to_float(t), static_cast<int>(h), static_cast<int>(w), 3, 2.0f, -1.0f);
    for (float& v : im.data()) v = std::clamp(v, 0.0f, 1.0f);
    return im;
  }

  int downsampling_factor() const override { return s_->factor; }
  int channels() const override { return s_->channels; }

 private:
  std::shared_ptr<const Session> s_;
};

class RemoteVelocity final : public VelocityModel {
 public:
  RemoteVelocity(std::shared_ptr<const Session> s, const RemoteExemplars& ex)
      : s_(std::move(s)), codec_(s_) {
    const ModelMetadata& m = s_->velocity_meta;
    const oip::TensorMetadata* hs = declared(m, contract::kHiddenStates);
    const std::int64_t k = hs != nullptr ? hs->shape[2] : -1;
    const std::int64_t c4 = 4 * static_cast<std::int64_t>(s_->channels);
    if (k == 2 * c4) {
      control_ = true;
    } else if (k != -1 && k != c4) {
      throw BackendError(s_->client->where(s_->options.names.velocity) +
                         ": hidden_states declare K = " + std::to_string(k) + ", the codec's " +
                         std::to_string(s_->channels) + " channels give 4C = " +
                         std::to_string(c4) + " (or 8C with depth control)");
    }
    if (declared(m, contract::kExemplar) != nullptr && !ex.exemplars.empty()) {
      const int h = ex.exemplars.front().height();
      const int w = ex.exemplars.front().width();
      std::vector<float> all;
      for (const Image& e : ex.exemplars) {
        if (e.height() != h || e.width() != w) {
          throw InputError("the served velocity takes exemplars of one size ([B,3,He,We]); got " +
                           std::to_string(w) + "×" + std::to_string(h) + " and " +
                           std::to_string(e.width()) + "×" + std::to_string(e.height()) +
                           "; resize or crop them to one size");
        }
        const Image rgb = e.channels() == 3 ? e : convert_channels(e, 3);
        const std::vector<float> x = image_to_nchw(rgb);
        all.insert(all.end(), x.begin(), x.end());
      }
      exemplar_ = oip::fp32_tensor(contract::kExemplar,
                                   {static_cast<std::int64_t>(ex.exemplars.size()), 3, h, w}, all);
    }
    if (declared(m, contract::kSelfExemplar) != nullptr && ex.self_exemplar_source) {
      const Image rgb = ex.self_exemplar_source->channels() == 3
                            ? *ex.self_exemplar_source
                            : convert_channels(*ex.self_exemplar_source, 3);
      self_exemplar_ = oip::fp32_tensor(contract::kSelfExemplar, {1, 3, rgb.height(), rgb.width()},
                                        image_to_nchw(rgb));
    }
  }

  Latent velocity(const Latent& x_t, double sigma, const Conditioning& cond) const override {
    const std::string& model = s_->options.names.velocity;
    const std::string where = s_->client->where(model);
    if (x_t.channels() != s_->channels) {
      throw InputError("remote velocity: latent has " + std::to_string(x_t.channels()) +
                       " channels, the served codec " + std::to_string(s_->channels));
    }
    const ModelMetadata& m = s_->velocity_meta;
    const int c4 = 4 * x_t.channels();
    const std::int64_t n = static_cast<std::int64_t>(x_t.height() / 2) * (x_t.width() / 2);
    std::vector<float> tokens = pack_latent(x_t);
    std::int64_t k = c4;
    if (control_) {
      if (!cond.depth) {
        throw InputError(where + " takes depth control (K = 8C) but the call has no depth image");
      }
      const std::vector<float>& ctl = control_tokens(*cond.depth, x_t);
      std::vector<float> both(static_cast<std::size_t>(n) * 2 * c4);
      for (std::int64_t t = 0; t < n; ++t) {
        std::copy_n(tokens.data() + t * c4, c4, both.data() + t * 2 * c4);
        std::copy_n(ctl.data() + t * c4, c4, both.data() + t * 2 * c4 + c4);
      }
      tokens = std::move(both);
      k = 2 * c4;
    }
    std::vector<Tensor> in;
    in.push_back(oip::fp32_tensor(contract::kHiddenStates, {1, n, k}, tokens));
    const float s = static_cast<float>(sigma);
    in.push_back(oip::fp32_tensor(contract::kTimestep, {1}, std::span<const float>(&s, 1)));
    if (declared(m, contract::kGuidance) != nullptr) {
      const float g = static_cast<float>(s_->options.guidance);
      in.push_back(oip::fp32_tensor(contract::kGuidance, {1}, std::span<const float>(&g, 1)));
    }
    if (declared(m, contract::kImgIds) != nullptr) {
      in.push_back(
          oip::fp32_tensor(contract::kImgIds, {n, 3}, image_ids(x_t.height(), x_t.width())));
    }
    if (declared(m, contract::kEncoderHiddenStates) != nullptr ||
        declared(m, contract::kPooledProjections) != nullptr) {
      const auto [embeds, pooled] = text(cond.prompt);  // a copy: the cache may change
      if (declared(m, contract::kEncoderHiddenStates) != nullptr) in.push_back(embeds);
      if (declared(m, contract::kPooledProjections) != nullptr) in.push_back(pooled);
      if (declared(m, contract::kTxtIds) != nullptr) {
        const auto len = static_cast<int>(embeds.shape[1]);
        in.push_back(oip::fp32_tensor(contract::kTxtIds, {len, 3}, text_ids(len)));
      }
    } else if (declared(m, contract::kTxtIds) != nullptr) {
      throw BackendError(where + " declares txt_ids without encoder_hidden_states");
    }
    if (exemplar_) in.push_back(*exemplar_);
    if (self_exemplar_) in.push_back(*self_exemplar_);
    const InferResponse r =
        s_->client->infer(model, request_for(std::move(in), {contract::kVelocity}));
    const Tensor& v = output(r, contract::kVelocity, 3, where);
    if (v.shape[0] != 1 || v.shape[1] != n || v.shape[2] != c4) {
      throw BackendError(where + ": velocity of shape " + oip::shape_text(v.shape) +
                         "; expected [1, " + std::to_string(n) + ", " + std::to_string(c4) + "]");
    }
    return unpack_latent(oip::to_float(v), x_t.height(), x_t.width(), x_t.channels());
  }

 private:
  // The packed control latent of a depth image, cached by content (one depth per view).
  const std::vector<float>& control_tokens(const Image& depth, const Latent& x_t) const {
    const std::uint64_t h = content_hash(depth.data(), depth.height(), depth.width());
    std::lock_guard lock(mutex_);
    if (!control_cache_ || control_cache_->first != h) {
      const Latent z = codec_.encode(depth_control_image(depth));
      if (!same_shape(z, x_t)) {
        throw InputError("remote velocity: the depth image encodes to " +
                         std::to_string(z.width()) + "×" + std::to_string(z.height()) +
                         ", the latent is " + std::to_string(x_t.width()) + "×" +
                         std::to_string(x_t.height()));
      }
      control_cache_ = std::make_pair(h, pack_latent(z));
    }
    return control_cache_->second;
  }

  // prompt_embeds and pooled_projections of a prompt, from the text model; cached per prompt.
  std::pair<Tensor, Tensor> text(const std::string& prompt) const {
    std::lock_guard lock(mutex_);
    if (text_cache_ && text_prompt_ == prompt) return *text_cache_;
    if (!s_->text_meta) {
      throw BackendError(s_->client->where(s_->options.names.velocity) +
                         " takes text embeddings but no text model is configured");
    }
    const std::string& model = s_->options.names.text_encode;
    const std::string where = s_->client->where(model);
    const InferResponse r =
        s_->client->infer(model, request_for({oip::bytes_tensor(contract::kPrompt, {prompt})},
                                             {contract::kPromptEmbeds, contract::kPooledEmbeds}));
    Tensor e = output(r, contract::kPromptEmbeds, 3, where);
    Tensor p = output(r, contract::kPooledEmbeds, 2, where);
    e.name = contract::kEncoderHiddenStates;
    p.name = contract::kPooledProjections;
    if (e.datatype != oip::DataType::fp32) e = oip::fp32_tensor(e.name, e.shape, oip::to_float(e));
    if (p.datatype != oip::DataType::fp32) p = oip::fp32_tensor(p.name, p.shape, oip::to_float(p));
    text_prompt_ = prompt;
    text_cache_ = std::make_pair(std::move(e), std::move(p));
    return *text_cache_;
  }

  std::shared_ptr<const Session> s_;
  RemoteCodec codec_;
  bool control_ = false;
  std::optional<Tensor> exemplar_;
  std::optional<Tensor> self_exemplar_;
  // Caches; the sampler calls one instance from one thread, the mutex covers any other use.
  mutable std::mutex mutex_;
  mutable std::optional<std::pair<std::uint64_t, std::vector<float>>> control_cache_;
  mutable std::string text_prompt_;
  mutable std::optional<std::pair<Tensor, Tensor>> text_cache_;
};

class RemoteNormals final : public NormalPredictor {
 public:
  explicit RemoteNormals(std::shared_ptr<const Session> s) : s_(std::move(s)) {}

  Image predict(const Image& rgb, const Image& foreground) const override {
    const std::string& model = s_->options.names.normals;
    const std::string where = s_->client->where(model);
    if (rgb.channels() < 3 || foreground.channels() != 1 || rgb.height() != foreground.height() ||
        rgb.width() != foreground.width()) {
      throw InputError("remote normals: rgb must be H×W×3 and foreground H×W×1 of the same size");
    }
    const Image im = rgb.channels() == 3 ? rgb : convert_channels(rgb, 3);
    const int h = rgb.height();
    const int w = rgb.width();
    const InferResponse r = s_->client->infer(
        model, request_for({oip::fp32_tensor(contract::kImage, {1, 3, h, w}, image_to_nchw(im)),
                            oip::fp32_tensor(contract::kForeground, {1, 1, h, w},
                                             image_to_nchw(foreground))},
                           {contract::kNormals}));
    const Tensor& t = output(r, contract::kNormals, 4, where);
    if (t.shape[0] != 1 || t.shape[1] != 3 || t.shape[2] != h || t.shape[3] != w) {
      throw BackendError(where + ": normals of shape " + oip::shape_text(t.shape) +
                         "; expected [1, 3, " + std::to_string(h) + ", " + std::to_string(w) + "]");
    }
    return nchw_to_image(oip::to_float(t), h, w, 3);
  }

 private:
  std::shared_ptr<const Session> s_;
};

}  // namespace

RemoteParts make_remote_parts(const RemoteOptions& options, const RemoteExemplars& exemplars) {
  if (options.client.endpoint.empty()) {
    throw InputError(
        "the remote backend needs an endpoint (--endpoint http://HOST:PORT or "
        "run.endpoint in the config)");
  }
  if (options.default_downsample < 1) throw InputError("remote default downsample must be ≥ 1");
  auto s = std::make_shared<Session>();
  s->options = options;
  s->client = std::make_shared<const OipClient>(options.client);
  const OipClient& c = *s->client;
  const RemoteModelNames& n = options.names;
  auto fetch = [&](const std::string& name, ModelRole role) {
    ModelMetadata m = c.metadata(name);
    check_metadata(m, role, c.where(name));
    return m;
  };
  s->encode_meta = fetch(n.vae_encode, ModelRole::vae_encode);
  s->decode_meta = fetch(n.vae_decode, ModelRole::vae_decode);
  s->velocity_meta = fetch(n.velocity, ModelRole::velocity);
  s->factor = s->encode_meta.downsampling_factor.value_or(options.default_downsample);
  if (s->factor < 1) throw BackendError(c.where(n.vae_encode) + ": downsampling factor < 1");
  const std::int64_t ch = s->encode_meta.outputs.empty() ? -1 : [&] {
    for (const auto& o : s->encode_meta.outputs) {
      if (o.name == contract::kLatent) return o.shape[1];
    }
    return std::int64_t{-1};
  }();
  s->channels = ch > 0 ? static_cast<int>(ch) : 16;
  const ModelMetadata& vm = s->velocity_meta;
  if (declared(vm, contract::kEncoderHiddenStates) != nullptr ||
      declared(vm, contract::kPooledProjections) != nullptr) {
    s->text_meta = fetch(n.text_encode, ModelRole::text_encode);
  }
  if (!n.normals.empty()) s->normals_meta = fetch(n.normals, ModelRole::normals);

  RemoteParts parts;
  parts.codec = std::make_unique<RemoteCodec>(s);
  parts.velocity = std::make_unique<RemoteVelocity>(s, exemplars);
  if (!n.normals.empty()) parts.normals = std::make_unique<RemoteNormals>(s);
  parts.velocity_platform = vm.platform;
  return parts;
}

}  // namespace e3d
