#include "models/remote/server.hpp"

#include <cmath>
#include <cstring>
#include <list>
#include <mutex>
#include <utility>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "models/luminance_relief.hpp"
#include "models/pixel_codec.hpp"
#include "models/remote/contract.hpp"
#include "serving/protocol.hpp"
#include "serving/transport.hpp"

namespace e3d {

namespace {

using oip::InferRequest;
using oip::InferResponse;
using oip::ModelMetadata;
using oip::Tensor;
using oip::TensorMetadata;

// A request the server refuses with a status other than 400.
struct HttpError : std::runtime_error {
  HttpError(int s, const std::string& m) : std::runtime_error(m), status(s) {}
  int status;
};

ServeReply json_reply(int status, const std::string& body) { return {status, body, std::nullopt}; }
ServeReply error_reply(int status, const std::string& message) {
  return json_reply(status, oip::encode_error(message));
}

std::vector<std::string_view> split_path(std::string_view path) {
  std::vector<std::string_view> parts;
  const std::size_t q = path.find('?');
  if (q != std::string_view::npos) path = path.substr(0, q);
  std::size_t at = 0;
  while (at < path.size()) {
    const std::size_t next = path.find('/', at);
    const std::size_t end = next == std::string_view::npos ? path.size() : next;
    if (end > at) parts.push_back(path.substr(at, end - at));
    at = end + 1;
  }
  return parts;
}

std::uint64_t hash_bytes(std::uint64_t h, const void* data, std::size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

std::uint64_t hash_tensor(std::uint64_t h, const Tensor* t) {
  if (t == nullptr) return hash_bytes(h, "none", 4);
  h = hash_bytes(h, t->name.data(), t->name.size());
  h = hash_bytes(h, t->shape.data(), t->shape.size() * sizeof(std::int64_t));
  return hash_bytes(h, t->raw.data(), t->raw.size());
}

TensorMetadata fp32(const char* name, std::vector<std::int64_t> shape, bool optional = false) {
  return {name, oip::DataType::fp32, std::move(shape), optional};
}

}  // namespace

struct ModelServer::Impl {
  explicit Impl(const ServeOptions& o)
      : options(o), codec(PixelCodecOptions{o.working_downsample}) {
    using namespace contract;
    const RemoteModelNames names;
    auto meta = [&](const std::string& name, std::vector<TensorMetadata> in,
                    std::vector<TensorMetadata> out) {
      ModelMetadata m;
      m.name = name;
      m.versions = {"1"};
      m.platform = kBuiltinPlatform;
      m.inputs = std::move(in);
      m.outputs = std::move(out);
      return m;
    };
    ModelMetadata enc =
        meta(names.vae_encode, {fp32(kImage, {1, 3, -1, -1})}, {fp32(kLatent, {1, 3, -1, -1})});
    enc.downsampling_factor = o.working_downsample;
    ModelMetadata dec =
        meta(names.vae_decode, {fp32(kLatent, {1, 3, -1, -1})}, {fp32(kImage, {1, 3, -1, -1})});
    dec.downsampling_factor = o.working_downsample;
    models = {
        enc, dec,
        meta(names.velocity,
             {fp32(kHiddenStates, {1, -1, 12}), fp32(kTimestep, {1}), fp32(kImgIds, {-1, 3}),
              fp32(kExemplar, {-1, 3, -1, -1}, true), fp32(kSelfExemplar, {1, 3, -1, -1}, true)},
             {fp32(kVelocity, {1, -1, 12})}),
        meta(names.normals, {fp32(kImage, {1, 3, -1, -1}), fp32(kForeground, {1, 1, -1, -1})},
             {fp32(kNormals, {1, 3, -1, -1})})};
  }

  const ModelMetadata* find(std::string_view name) const {
    for (const ModelMetadata& m : models) {
      if (m.name == name) return &m;
    }
    return nullptr;
  }

  ServeReply route(std::string_view method, std::string_view path, std::string_view body,
                   std::optional<std::size_t> json_size) const;
  InferResponse infer(const ModelMetadata& m, const InferRequest& r) const;
  std::shared_ptr<const PatchPriorVelocity> prior(const Tensor* exemplar, const Tensor* self) const;

  const ServeOptions& options;
  PixelCodec codec;
  LuminanceReliefPredictor relief;
  std::vector<ModelMetadata> models;
  mutable std::mutex cache_mutex;
  mutable std::list<std::pair<std::uint64_t, std::shared_ptr<const PatchPriorVelocity>>> cache;
};

namespace {

// Checks the request against the model's metadata: declared names, datatypes, shapes, required
// inputs present, requested outputs declared, finite floats.
void validate(const ModelMetadata& m, const InferRequest& r) {
  auto names = [](const std::vector<TensorMetadata>& list) {
    std::string s;
    for (const TensorMetadata& t : list) s += (s.empty() ? "" : ", ") + t.name;
    return s;
  };
  for (const Tensor& t : r.inputs) {
    const TensorMetadata* d = nullptr;
    for (const TensorMetadata& x : m.inputs) {
      if (x.name == t.name) d = &x;
    }
    if (d == nullptr) {
      throw InputError("model '" + m.name + "' has no input '" + t.name +
                       "'; its inputs: " + names(m.inputs));
    }
    if (t.datatype != d->datatype) {
      throw InputError("input '" + t.name + "' is " + std::string(oip::datatype_name(t.datatype)) +
                       ", model '" + m.name + "' takes " +
                       std::string(oip::datatype_name(d->datatype)));
    }
    if (!oip::shape_matches(d->shape, t.shape)) {
      throw InputError("input '" + t.name + "' has shape " + oip::shape_text(t.shape) +
                       ", model '" + m.name + "' takes " + oip::shape_text(d->shape) +
                       " (−1: any size)");
    }
    if (t.datatype == oip::DataType::fp32) {
      const std::size_t n = t.raw.size() / 4;
      for (std::size_t i = 0; i < n; ++i) {
        float v;
        std::memcpy(&v, t.raw.data() + 4 * i, 4);
        if (!std::isfinite(v)) throw InputError("input '" + t.name + "' holds NaN or infinity");
      }
    }
  }
  for (const TensorMetadata& d : m.inputs) {
    if (!d.optional && oip::find_tensor(r.inputs, d.name) == nullptr) {
      throw InputError("model '" + m.name + "' needs input '" + d.name + "' " +
                       std::string(oip::datatype_name(d.datatype)) + " " +
                       oip::shape_text(d.shape));
    }
  }
  for (const oip::RequestedOutput& o : r.outputs) {
    bool found = false;
    for (const TensorMetadata& d : m.outputs) found = found || d.name == o.name;
    if (!found) {
      throw InputError("model '" + m.name + "' has no output '" + o.name +
                       "'; its outputs: " + names(m.outputs));
    }
  }
}

int dim(const Tensor& t, std::size_t i) { return static_cast<int>(t.shape[i]); }

}  // namespace

std::shared_ptr<const PatchPriorVelocity> ModelServer::Impl::prior(const Tensor* exemplar,
                                                                   const Tensor* self) const {
  if (exemplar == nullptr && self == nullptr) {
    throw InputError("the builtin velocity needs the images its prior is built from: give input '" +
                     std::string(contract::kExemplar) + "' or '" + contract::kSelfExemplar + "'");
  }
  const std::uint64_t key = hash_tensor(hash_tensor(1469598103934665603ull, exemplar), self);
  {
    std::lock_guard lock(cache_mutex);
    for (auto it = cache.begin(); it != cache.end(); ++it) {
      if (it->first == key) {
        cache.splice(cache.begin(), cache, it);
        return cache.front().second;
      }
    }
  }
  // Built outside the lock: two identical concurrent requests may both build; both are correct.
  PriorImages images;
  if (exemplar != nullptr) {
    const int b = dim(*exemplar, 0);
    const int h = dim(*exemplar, 2);
    const int w = dim(*exemplar, 3);
    const std::vector<float> all = oip::to_float(*exemplar);
    const std::size_t per = static_cast<std::size_t>(3) * h * w;
    for (int i = 0; i < b; ++i) {
      images.exemplars.push_back(
          nchw_to_image(std::span<const float>(all).subspan(i * per, per), h, w, 3));
    }
  }
  if (self != nullptr) {
    images.self_exemplar_source =
        nchw_to_image(oip::to_float(*self), dim(*self, 2), dim(*self, 3), 3);
  }
  images.self_exemplar_factors = options.self_exemplar_factors;
  std::shared_ptr<const PatchPriorVelocity> backend =
      make_builtin_prior(codec, images, options.patch);
  std::lock_guard lock(cache_mutex);
  cache.emplace_front(key, backend);
  while (cache.size() > static_cast<std::size_t>(std::max(1, options.prior_cache)))
    cache.pop_back();
  return backend;
}

InferResponse ModelServer::Impl::infer(const ModelMetadata& m, const InferRequest& r) const {
  using namespace contract;
  validate(m, r);
  InferResponse out;
  out.model_name = m.name;
  out.model_version = "1";
  out.id = r.id;
  const int f = options.working_downsample;
  const RemoteModelNames names;
  if (m.name == names.vae_encode) {
    const Tensor& t = *oip::find_tensor(r.inputs, kImage);
    const int h = dim(t, 2);
    const int w = dim(t, 3);
    if (h < 1 || w < 1 || h % f != 0 || w % f != 0) {
      throw InputError("image " + std::to_string(w) + "×" + std::to_string(h) +
                       " is not a positive multiple of the working downsample " +
                       std::to_string(f));
    }
    const Latent z = codec.encode(nchw_to_image(oip::to_float(t), h, w, 3, 2.0f, -1.0f));
    out.outputs.push_back(
        oip::fp32_tensor(kLatent, {1, 3, z.height(), z.width()}, latent_to_nchw(z)));
  } else if (m.name == names.vae_decode) {
    const Tensor& t = *oip::find_tensor(r.inputs, kLatent);
    if (dim(t, 2) < 1 || dim(t, 3) < 1) throw InputError("latent of zero size");
    const Image im = codec.decode(nchw_to_latent(oip::to_float(t), dim(t, 2), dim(t, 3), 3));
    out.outputs.push_back(
        oip::fp32_tensor(kImage, {1, 3, im.height(), im.width()}, image_to_nchw(im, 2.0f, -1.0f)));
  } else if (m.name == names.velocity) {
    const Tensor& hs = *oip::find_tensor(r.inputs, kHiddenStates);
    const Tensor& ts = *oip::find_tensor(r.inputs, kTimestep);
    const Tensor& ids = *oip::find_tensor(r.inputs, kImgIds);
    const auto n = static_cast<std::size_t>(hs.shape[1]);
    if (static_cast<std::size_t>(ids.shape[0]) != n) {
      throw InputError("img_ids has " + std::to_string(ids.shape[0]) + " rows, hidden_states " +
                       std::to_string(n) + " tokens");
    }
    const auto [h, w] = latent_size_from_ids(oip::to_float(ids), n);
    const float sigma = oip::to_float(ts)[0];
    if (!(sigma > 0.0f && sigma <= 1.0f)) {
      throw InputError("timestep must be σ in (0, 1] (the contract's convention), got " +
                       std::to_string(sigma));
    }
    const std::shared_ptr<const PatchPriorVelocity> b =
        prior(oip::find_tensor(r.inputs, kExemplar), oip::find_tensor(r.inputs, kSelfExemplar));
    const Latent x = unpack_latent(oip::to_float(hs), h, w, 3);
    const Latent v = b->velocity(x, sigma, Conditioning{});
    out.outputs.push_back(
        oip::fp32_tensor(kVelocity, {1, static_cast<std::int64_t>(n), 12}, pack_latent(v)));
  } else if (m.name == names.normals) {
    const Tensor& im = *oip::find_tensor(r.inputs, kImage);
    const Tensor& fg = *oip::find_tensor(r.inputs, kForeground);
    const int h = dim(im, 2);
    const int w = dim(im, 3);
    if (dim(fg, 2) != h || dim(fg, 3) != w || h < 1 || w < 1) {
      throw InputError("foreground " + oip::shape_text(fg.shape) + " does not match image " +
                       oip::shape_text(im.shape));
    }
    const Image n = relief.predict(nchw_to_image(oip::to_float(im), h, w, 3),
                                   nchw_to_image(oip::to_float(fg), h, w, 1));
    out.outputs.push_back(oip::fp32_tensor(kNormals, {1, 3, h, w}, image_to_nchw(n)));
  }
  if (!r.outputs.empty()) {
    std::vector<Tensor> kept;
    for (Tensor& t : out.outputs) {
      for (const oip::RequestedOutput& o : r.outputs) {
        if (o.name == t.name) {
          kept.push_back(std::move(t));
          break;
        }
      }
    }
    out.outputs = std::move(kept);
  }
  return out;
}

ServeReply ModelServer::Impl::route(std::string_view method, std::string_view path,
                                    std::string_view body,
                                    std::optional<std::size_t> json_size) const {
  const std::vector<std::string_view> p = split_path(path);
  auto need = [&](std::string_view m) {
    if (method != m) {
      throw HttpError(405, std::string(method) + " is not allowed on " + std::string(path) +
                               "; use " + std::string(m));
    }
  };
  if (p.empty() || p[0] != "v2") throw HttpError(404, "no route " + std::string(path));
  if (p.size() == 1) {
    need("GET");
    return json_reply(200, nlohmann::json{{"name", "elevate3d"},
                                          {"version", "1"},
                                          {"extensions", {"binary_tensor_data"}}}
                               .dump());
  }
  if (p[1] == "health" && p.size() == 3 && (p[2] == "live" || p[2] == "ready")) {
    need("GET");
    return json_reply(200, nlohmann::json{{std::string(p[2]), true}}.dump());
  }
  if (p[1] == "models" && p.size() >= 3) {
    const ModelMetadata* m = find(p[2]);
    if (m == nullptr) {
      std::string valid;
      for (const ModelMetadata& x : models) valid += (valid.empty() ? "" : ", ") + x.name;
      throw HttpError(404, "unknown model '" + std::string(p[2]) + "'; served: " + valid);
    }
    std::size_t at = 3;
    if (p.size() >= 5 && p[3] == "versions") {
      if (p[4] != "1") {
        throw HttpError(
            404, "model '" + m->name + "' has no version '" + std::string(p[4]) + "'; served: 1");
      }
      at = 5;
    }
    if (p.size() == at) {
      need("GET");
      return json_reply(200, oip::encode_metadata(*m));
    }
    if (p.size() == at + 1 && p[at] == "ready") {
      need("GET");
      return json_reply(200, nlohmann::json{{"name", m->name}, {"ready", true}}.dump());
    }
    if (p.size() == at + 1 && p[at] == "infer") {
      need("POST");
      const InferRequest r = oip::decode_request(body, json_size);
      const InferResponse out = infer(*m, r);
      // std::vector<bool> has no contiguous storage, hence the array.
      const std::size_t n = out.outputs.size();
      std::unique_ptr<bool[]> flags(new bool[n + 1]);
      for (std::size_t i = 0; i < n; ++i) flags[i] = oip::wants_binary(r, out.outputs[i].name);
      const oip::WireMessage w = oip::encode_response(out, std::span<const bool>(flags.get(), n));
      return {200, w.body, w.json_size};
    }
  }
  throw HttpError(404, "no route " + std::string(path));
}

ModelServer::ModelServer(ServeOptions options) : options_(std::move(options)) {
  if (options_.working_downsample < 1) throw InputError("serve: --downsample must be ≥ 1");
  if (options_.threads < 1) throw InputError("serve: --threads must be ≥ 1");
  if (options_.max_request_bytes < 1024)
    throw InputError("serve: the request limit must be ≥ 1 KiB");
  if (options_.port < 0 || options_.port > 65535) throw InputError("serve: port out of range");
  impl_ = std::make_unique<Impl>(options_);
  transport_ = std::make_unique<ServeTransport>(
      options_, [this](std::string_view method, std::string_view path, std::string_view body,
                       std::optional<std::size_t> json_size, std::string_view authorization) {
        return handle(method, path, body, json_size, authorization);
      });
}

ModelServer::~ModelServer() = default;

ServeReply ModelServer::handle(std::string_view method, std::string_view path,
                               std::string_view body, std::optional<std::size_t> json_size,
                               std::string_view authorization) const {
  try {
    if (!options_.bearer_token.empty() && authorization != "Bearer " + options_.bearer_token) {
      return error_reply(401, "missing or wrong bearer token (Authorization: Bearer ...)");
    }
    return impl_->route(method, path, body, json_size);
  } catch (const HttpError& e) {
    return error_reply(e.status, e.what());
  } catch (const InputError& e) {
    return error_reply(400, e.what());
  } catch (const std::bad_alloc&) {
    return error_reply(500, "out of memory serving the request");
  } catch (const std::exception& e) {
    return error_reply(500, std::string("model failure: ") + e.what());
  } catch (...) {
    return error_reply(500, "model failure");
  }
}

int ModelServer::bind() { return transport_->bind(); }

void ModelServer::run() { transport_->run(); }

void ModelServer::stop() { transport_->stop(); }

ServeStats ModelServer::stats() const { return transport_->stats(); }

}  // namespace e3d
