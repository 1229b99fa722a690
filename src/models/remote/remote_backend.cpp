#include "models/remote/remote_backend.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <utility>

#include "core/error.hpp"

namespace e3d {

namespace {

using oip::InferRequest;
using oip::InferResponse;
using oip::ModelMetadata;
using oip::Tensor;

const oip::TensorMetadata* declared(const std::vector<oip::TensorMetadata>& list,
                                    const char* name) {
  for (const oip::TensorMetadata& t : list) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

const oip::TensorMetadata* declared(const ModelMetadata& m, const char* name) {
  return declared(m.inputs, name);
}

// The output `name` of a response: present, of rank `rank`, a float datatype (FP32 as the
// contract says; FP16 is converted), returned as finite float32 values. BackendError otherwise.
std::vector<float> float_output(const InferResponse& r, const char* name, std::size_t rank,
                                const std::string& where, std::vector<std::int64_t>* shape) {
  const Tensor* t = oip::find_tensor(r.outputs, name);
  if (t == nullptr) throw BackendError(where + ": the response has no output '" + name + "'");
  if (t->shape.size() != rank ||
      (t->datatype != oip::DataType::fp32 && t->datatype != oip::DataType::fp16)) {
    throw BackendError(where + ": output '" + std::string(name) + "' has shape " +
                       oip::shape_text(t->shape) + " (" +
                       std::string(oip::datatype_name(t->datatype)) +
                       "), the contract wants rank " + std::to_string(rank) + " FP32");
  }
  std::vector<float> values = oip::to_float(*t);
  const auto bad =
      std::find_if(values.begin(), values.end(), [](float v) { return !std::isfinite(v); });
  if (bad != values.end()) {
    throw BackendError(where + ": output '" + std::string(name) + "' holds a non-finite value (" +
                       std::to_string(*bad) + " at element " +
                       std::to_string(bad - values.begin()) + " of " +
                       std::to_string(values.size()) + ")");
  }
  *shape = t->shape;
  return values;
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

std::string shape_expected(std::initializer_list<std::int64_t> dims) {
  const std::vector<std::int64_t> v(dims);
  return oip::shape_text(v);
}

}  // namespace

struct RemoteModels::Session {
  std::shared_ptr<const OipClient> client;
  RemoteOptions options;
  ModelMetadata encode_meta, decode_meta, velocity_meta;
  std::optional<ModelMetadata> text_meta, normals_meta;
  int factor = 8;
  int channels = 16;
  bool control = false;
  bool prompt_id = false;  // velocity takes prompt_id and the text model gives one

  // Caches and counters, shared by every velocity model of the session.
  mutable std::mutex mutex;
  mutable std::optional<std::pair<std::uint64_t, std::vector<float>>> control_cache;
  // Per prompt: the worker's id, and the embeddings once they were needed inline.
  struct Text {
    std::string id;
    std::optional<std::pair<Tensor, Tensor>> embeddings;
  };
  mutable std::map<std::string, Text> text_cache;
  mutable bool inline_text = false;  // the worker did not know its own ids: send embeddings
  mutable RemoteCallStats stats;

  [[nodiscard]] Latent encode(const Image& rgb) const;
  [[nodiscard]] Image decode(const Latent& latent) const;
  [[nodiscard]] std::string encode_prompt_id(const std::string& prompt) const;
  [[nodiscard]] std::pair<Tensor, Tensor> encode_prompt_embeddings(const std::string& prompt) const;
};

Latent RemoteModels::Session::encode(const Image& rgb) const {
  const std::string& model = options.names.vae_encode;
  if (rgb.channels() != 3) throw InputError("remote codec: encode takes an H×W×3 image");
  if (rgb.height() % factor != 0 || rgb.width() % factor != 0) {
    throw InputError("remote codec: image " + std::to_string(rgb.width()) + "×" +
                     std::to_string(rgb.height()) + " is not a multiple of the factor " +
                     std::to_string(factor));
  }
  // Contract: the encoder takes [−1, 1].
  const std::vector<float> x = image_to_nchw(rgb, 2.0f, -1.0f);
  const InferResponse r = client->infer(
      model, request_for({oip::fp32_tensor(contract::kImage, {1, 3, rgb.height(), rgb.width()}, x)},
                         {contract::kLatent}));
  const std::string where = client->where(model);
  std::vector<std::int64_t> shape;
  const std::vector<float> v = float_output(r, contract::kLatent, 4, where, &shape);
  const std::int64_t h = rgb.height() / factor;
  const std::int64_t w = rgb.width() / factor;
  if (shape[0] != 1 || shape[1] != channels || shape[2] != h || shape[3] != w) {
    throw BackendError(where + ": latent of shape " + oip::shape_text(shape) + " for a " +
                       std::to_string(rgb.width()) + "×" + std::to_string(rgb.height()) +
                       " image; expected " + shape_expected({1, channels, h, w}));
  }
  return nchw_to_latent(v, static_cast<int>(h), static_cast<int>(w), channels);
}

Image RemoteModels::Session::decode(const Latent& latent) const {
  const std::string& model = options.names.vae_decode;
  if (latent.channels() != channels) {
    throw InputError("remote codec: latent has " + std::to_string(latent.channels()) +
                     " channels, the served codec " + std::to_string(channels));
  }
  const InferResponse r = client->infer(
      model, request_for({oip::fp32_tensor(contract::kLatent,
                                           {1, latent.channels(), latent.height(), latent.width()},
                                           latent_to_nchw(latent))},
                         {contract::kImage}));
  const std::string where = client->where(model);
  std::vector<std::int64_t> shape;
  const std::vector<float> v = float_output(r, contract::kImage, 4, where, &shape);
  const std::int64_t h = static_cast<std::int64_t>(latent.height()) * factor;
  const std::int64_t w = static_cast<std::int64_t>(latent.width()) * factor;
  if (shape[0] != 1 || shape[1] != 3 || shape[2] != h || shape[3] != w) {
    throw BackendError(where + ": image of shape " + oip::shape_text(shape) + "; expected " +
                       shape_expected({1, 3, h, w}));
  }
  Image im = nchw_to_image(v, static_cast<int>(h), static_cast<int>(w), 3, 2.0f, -1.0f);
  for (float& x : im.data()) x = std::clamp(x, 0.0f, 1.0f);
  return im;
}

// The worker's id of `prompt`: the text model encodes it and keeps the embeddings (caller holds
// the mutex).
std::string RemoteModels::Session::encode_prompt_id(const std::string& prompt) const {
  const std::string& model = options.names.text_encode;
  const std::string where = client->where(model);
  ++stats.text_calls;
  const InferResponse r = client->infer(
      model, request_for({oip::bytes_tensor(contract::kPrompt, {prompt})}, {contract::kPromptId}));
  const Tensor* t = oip::find_tensor(r.outputs, contract::kPromptId);
  if (t == nullptr || t->datatype != oip::DataType::bytes || t->strings.size() != 1 ||
      t->strings[0].empty()) {
    throw BackendError(where + ": the answer has no BYTES [1] output '" +
                       std::string(contract::kPromptId) + "'");
  }
  return t->strings[0];
}

// prompt_embeds and pooled_projections of a prompt, from the text model (caller holds the mutex).
std::pair<Tensor, Tensor> RemoteModels::Session::encode_prompt_embeddings(
    const std::string& prompt) const {
  const std::string& model = options.names.text_encode;
  const std::string where = client->where(model);
  ++stats.text_calls;
  const InferResponse r =
      client->infer(model, request_for({oip::bytes_tensor(contract::kPrompt, {prompt})},
                                       {contract::kPromptEmbeds, contract::kPooledEmbeds}));
  std::vector<std::int64_t> es, ps;
  const std::vector<float> e = float_output(r, contract::kPromptEmbeds, 3, where, &es);
  const std::vector<float> p = float_output(r, contract::kPooledEmbeds, 2, where, &ps);
  return {oip::fp32_tensor(contract::kEncoderHiddenStates, es, e),
          oip::fp32_tensor(contract::kPooledProjections, ps, p)};
}

namespace {

class RemoteCodec final : public LatentCodec {
 public:
  explicit RemoteCodec(std::shared_ptr<const RemoteModels::Session> s) : s_(std::move(s)) {}
  Latent encode(const Image& rgb) const override { return s_->encode(rgb); }
  Image decode(const Latent& latent) const override { return s_->decode(latent); }
  int downsampling_factor() const override { return s_->factor; }
  int channels() const override { return s_->channels; }

 private:
  std::shared_ptr<const RemoteModels::Session> s_;
};

class RemoteVelocity final : public VelocityModel {
 public:
  RemoteVelocity(std::shared_ptr<const RemoteModels::Session> s, const RemoteExemplars& ex)
      : s_(std::move(s)) {
    const ModelMetadata& m = s_->velocity_meta;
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
    if (s_->control) {
      if (!cond.depth) {
        throw InputError(where + " takes depth control (K = 8C) but the call has no depth image");
      }
      const std::vector<float> ctl = control_tokens(*cond.depth, x_t);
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
    if (exemplar_) in.push_back(*exemplar_);
    if (self_exemplar_) in.push_back(*self_exemplar_);
    const bool text = declared(m, contract::kEncoderHiddenStates) != nullptr ||
                      declared(m, contract::kPooledProjections) != nullptr;
    if (!text && declared(m, contract::kTxtIds) != nullptr) {
      throw BackendError(where + " declares txt_ids without encoder_hidden_states");
    }

    const InferResponse r = [&] {
      if (!text) return call(model, std::move(in));
      // By prompt id while the worker keeps the embeddings; a 410 (the id is gone) re-encodes
      // once, and a worker that still does not know it gets the embeddings inline from then on.
      for (int attempt = 0; attempt < 2 && by_id(); ++attempt) {
        std::vector<Tensor> with = in;
        with.push_back(oip::bytes_tensor(contract::kPromptId, {prompt_id(cond.prompt)}));
        try {
          return call(model, std::move(with));
        } catch (const RemoteStatusError& e) {
          if (e.status() != contract::kPromptNotCachedStatus) throw;
          std::lock_guard lock(s_->mutex);
          s_->text_cache.erase(cond.prompt);
          if (attempt == 0) {
            ++s_->stats.prompt_reencodes;
            spdlog::info("{}: the worker no longer holds the prompt; encoding it again", where);
          } else {
            spdlog::warn(
                "{}: the worker does not keep the prompt ids its text model gives "
                "(a text model on another worker?); sending the embeddings with every "
                "call",
                where);
            s_->inline_text = true;
          }
        }
      }
      const auto [embeds, pooled] = embeddings(cond.prompt);
      if (declared(m, contract::kEncoderHiddenStates) != nullptr) in.push_back(embeds);
      if (declared(m, contract::kPooledProjections) != nullptr) in.push_back(pooled);
      if (declared(m, contract::kTxtIds) != nullptr) {
        const auto len = static_cast<int>(embeds.shape[1]);
        in.push_back(oip::fp32_tensor(contract::kTxtIds, {len, 3}, text_ids(len)));
      }
      return call(model, std::move(in));
    }();
    std::vector<std::int64_t> shape;
    const std::vector<float> v = float_output(r, contract::kVelocity, 3, where, &shape);
    if (shape[0] != 1 || shape[1] != n || shape[2] != c4) {
      throw BackendError(where + ": velocity of shape " + oip::shape_text(shape) + "; expected " +
                         shape_expected({1, n, c4}));
    }
    return unpack_latent(v, x_t.height(), x_t.width(), x_t.channels());
  }

 private:
  InferResponse call(const std::string& model, std::vector<Tensor> in) const {
    InferRequest req = request_for(std::move(in), {contract::kVelocity});
    {
      std::lock_guard lock(s_->mutex);
      ++s_->stats.velocity_calls;
      std::int64_t bytes = 0;
      for (const Tensor& t : req.inputs) {
        bytes += static_cast<std::int64_t>(t.raw.size());
        for (const std::string& x : t.strings) bytes += static_cast<std::int64_t>(x.size()) + 4;
      }
      s_->stats.request_bytes_last = bytes;
    }
    return s_->client->infer(model, std::move(req));
  }

  bool by_id() const {
    std::lock_guard lock(s_->mutex);
    return s_->prompt_id && !s_->inline_text && !s_->options.inline_prompt_embeddings;
  }

  std::string prompt_id(const std::string& prompt) const {
    std::lock_guard lock(s_->mutex);
    RemoteModels::Session::Text& t = s_->text_cache[prompt];
    if (t.id.empty()) t.id = s_->encode_prompt_id(prompt);
    return t.id;
  }

  std::pair<Tensor, Tensor> embeddings(const std::string& prompt) const {
    std::lock_guard lock(s_->mutex);
    if (!s_->text_meta) {
      throw BackendError(s_->client->where(s_->options.names.velocity) +
                         " takes text embeddings but no text model is configured");
    }
    RemoteModels::Session::Text& t = s_->text_cache[prompt];
    if (!t.embeddings) t.embeddings = s_->encode_prompt_embeddings(prompt);
    return *t.embeddings;  // a copy: the cache may change
  }

  // The packed control latent of a depth image, cached by content (one depth per view).
  std::vector<float> control_tokens(const Image& depth, const Latent& x_t) const {
    const std::uint64_t h = content_hash(depth.data(), depth.height(), depth.width());
    {
      std::lock_guard lock(s_->mutex);
      if (s_->control_cache && s_->control_cache->first == h) return s_->control_cache->second;
    }
    const Latent z = s_->encode(depth_control_image(depth));
    if (!same_shape(z, x_t)) {
      throw InputError("remote velocity: the depth image encodes to " + std::to_string(z.width()) +
                       "×" + std::to_string(z.height()) + ", the latent is " +
                       std::to_string(x_t.width()) + "×" + std::to_string(x_t.height()));
    }
    std::lock_guard lock(s_->mutex);
    s_->control_cache = std::make_pair(h, pack_latent(z));
    return s_->control_cache->second;
  }

  std::shared_ptr<const RemoteModels::Session> s_;
  std::optional<Tensor> exemplar_;
  std::optional<Tensor> self_exemplar_;
};

class RemoteNormals final : public NormalPredictor {
 public:
  explicit RemoteNormals(std::shared_ptr<const RemoteModels::Session> s) : s_(std::move(s)) {}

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
    std::vector<std::int64_t> shape;
    const std::vector<float> v = float_output(r, contract::kNormals, 4, where, &shape);
    if (shape[0] != 1 || shape[1] != 3 || shape[2] != h || shape[3] != w) {
      throw BackendError(where + ": normals of shape " + oip::shape_text(shape) + "; expected " +
                         shape_expected({1, 3, h, w}));
    }
    return nchw_to_image(v, h, w, 3);
  }

 private:
  std::shared_ptr<const RemoteModels::Session> s_;
};

}  // namespace

RemoteModels::RemoteModels(const RemoteOptions& options) {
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
  std::int64_t ch = -1;
  for (const auto& o : s->encode_meta.outputs) {
    if (o.name == contract::kLatent) ch = o.shape[1];
  }
  s->channels = ch > 0 ? static_cast<int>(ch) : 16;
  const ModelMetadata& vm = s->velocity_meta;
  const oip::TensorMetadata* hs = declared(vm, contract::kHiddenStates);
  const std::int64_t k = hs != nullptr ? hs->shape[2] : -1;
  const std::int64_t c4 = 4 * static_cast<std::int64_t>(s->channels);
  if (k == 2 * c4) {
    s->control = true;
  } else if (k != -1 && k != c4) {
    throw BackendError(c.where(n.velocity) + ": hidden_states declare K = " + std::to_string(k) +
                       ", the codec's " + std::to_string(s->channels) +
                       " channels give 4C = " + std::to_string(c4) + " (or 8C with depth control)");
  }
  if (declared(vm, contract::kEncoderHiddenStates) != nullptr ||
      declared(vm, contract::kPooledProjections) != nullptr) {
    s->text_meta = fetch(n.text_encode, ModelRole::text_encode);
    s->prompt_id = declared(vm, contract::kPromptId) != nullptr &&
                   declared(s->text_meta->outputs, contract::kPromptId) != nullptr;
  }
  if (!n.normals.empty()) s->normals_meta = fetch(n.normals, ModelRole::normals);
  s_ = s;
  codec_ = std::make_unique<RemoteCodec>(s);
  if (!n.normals.empty()) normals_ = std::make_unique<RemoteNormals>(s);
}

RemoteModels::~RemoteModels() = default;

const LatentCodec& RemoteModels::codec() const { return *codec_; }

std::unique_ptr<VelocityModel> RemoteModels::velocity(const RemoteExemplars& exemplars) const {
  return std::make_unique<RemoteVelocity>(s_, exemplars);
}

const NormalPredictor* RemoteModels::normals() const { return normals_.get(); }
const std::string& RemoteModels::velocity_platform() const { return s_->velocity_meta.platform; }
bool RemoteModels::takes_depth_control() const { return s_->control; }
bool RemoteModels::uses_prompt_id() const {
  std::lock_guard lock(s_->mutex);
  return s_->prompt_id && !s_->inline_text && !s_->options.inline_prompt_embeddings;
}

const oip::ModelMetadata* RemoteModels::metadata(ModelRole role) const {
  switch (role) {
    case ModelRole::vae_encode:
      return &s_->encode_meta;
    case ModelRole::vae_decode:
      return &s_->decode_meta;
    case ModelRole::velocity:
      return &s_->velocity_meta;
    case ModelRole::text_encode:
      return s_->text_meta ? &*s_->text_meta : nullptr;
    case ModelRole::normals:
      return s_->normals_meta ? &*s_->normals_meta : nullptr;
  }
  return nullptr;
}

const OipClient& RemoteModels::client() const { return *s_->client; }
const RemoteOptions& RemoteModels::options() const { return s_->options; }
RemoteCallStats RemoteModels::stats() const {
  std::lock_guard lock(s_->mutex);
  return s_->stats;
}

}  // namespace e3d
