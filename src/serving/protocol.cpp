#include "serving/protocol.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "serving/protocol_detail.hpp"

namespace e3d::oip {

// The binary extension is little-endian; raw tensors are copied as they lie in memory.
static_assert(std::endian::native == std::endian::little,
              "the binary tensor extension assumes a little-endian host");

namespace {

using detail::float_to_half;
using detail::half_to_float;
using detail::visit_numeric;

using nlohmann::json;

constexpr std::size_t kMaxElements = std::size_t{1} << 32;

template <typename T>
void append_values(const json& node, std::vector<T>& out, const std::string& tensor) {
  if (node.is_array()) {
    for (const json& e : node) append_values(e, out, tensor);
    return;
  }
  if (node.is_boolean()) {
    out.push_back(static_cast<T>(node.get<bool>() ? 1 : 0));
  } else if (node.is_number()) {
    out.push_back(static_cast<T>(node.get<double>()));
  } else {
    throw InputError("tensor '" + tensor + "': \"data\" holds a non-numeric value " +
                     node.dump().substr(0, 40));
  }
}

template <typename T>
std::vector<unsigned char> raw_of(const std::vector<T>& values) {
  std::vector<unsigned char> raw(values.size() * sizeof(T));
  if (!raw.empty()) std::memcpy(raw.data(), values.data(), raw.size());
  return raw;
}

template <typename T>
json json_values(const std::vector<unsigned char>& raw) {
  const std::size_t n = raw.size() / sizeof(T);
  json arr = json::array();
  arr.get_ref<json::array_t&>().reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    T v;
    std::memcpy(&v, raw.data() + i * sizeof(T), sizeof(T));
    if constexpr (std::is_same_v<T, float>) {
      arr.push_back(static_cast<double>(v));
    } else {
      arr.push_back(v);
    }
  }
  return arr;
}

json data_json(const Tensor& t) {
  if (t.datatype == DataType::bytes) return json(t.strings);
  if (t.datatype == DataType::boolean) {
    json arr = json::array();
    for (unsigned char c : t.raw) arr.push_back(c != 0);
    return arr;
  }
  if (t.datatype == DataType::fp16) {
    json arr = json::array();
    for (std::size_t i = 0; i + 1 < t.raw.size(); i += 2) {
      std::uint16_t h;
      std::memcpy(&h, t.raw.data() + i, 2);
      arr.push_back(static_cast<double>(half_to_float(h)));
    }
    return arr;
  }
  return visit_numeric(t.datatype, [&]<typename T>(T) { return json_values<T>(t.raw); });
}

std::vector<unsigned char> parse_json_data(const json& data, DataType type, const std::string& n) {
  if (type == DataType::fp16) {
    std::vector<float> v;
    append_values(data, v, n);
    std::vector<std::uint16_t> h(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) h[i] = float_to_half(v[i]);
    return raw_of(h);
  }
  return visit_numeric(type, [&]<typename T>(T) {
    std::vector<T> v;
    append_values(data, v, n);
    return raw_of(v);
  });
}

void flatten_strings(const json& node, std::vector<std::string>& out, const std::string& tensor) {
  if (node.is_array()) {
    for (const json& e : node) flatten_strings(e, out, tensor);
  } else if (node.is_string()) {
    out.push_back(node.get<std::string>());
  } else {
    throw InputError("tensor '" + tensor + "' (BYTES): \"data\" must hold strings");
  }
}

std::string binary_of(const Tensor& t) {
  if (t.datatype != DataType::bytes)
    return {reinterpret_cast<const char*>(t.raw.data()), t.raw.size()};
  std::string out;
  for (const std::string& s : t.strings) {
    const auto len = static_cast<std::uint32_t>(s.size());
    char b[4];
    std::memcpy(b, &len, 4);
    out.append(b, 4);
    out += s;
  }
  return out;
}

void parse_binary(std::string_view bytes, Tensor& t) {
  const std::size_t n = element_count(t.shape);
  if (t.datatype != DataType::bytes) {
    if (bytes.size() != n * datatype_size(t.datatype)) {
      throw InputError("tensor '" + t.name + "': binary_data_size " + std::to_string(bytes.size()) +
                       " does not match shape " + shape_text(t.shape) + " of " +
                       std::string(datatype_name(t.datatype)) + " (" +
                       std::to_string(n * datatype_size(t.datatype)) + " bytes)");
    }
    t.raw.assign(bytes.begin(), bytes.end());
    return;
  }
  std::size_t at = 0;
  while (at < bytes.size()) {
    if (bytes.size() - at < 4) throw InputError("tensor '" + t.name + "': truncated BYTES element");
    std::uint32_t len = 0;
    std::memcpy(&len, bytes.data() + at, 4);
    at += 4;
    if (bytes.size() - at < len)
      throw InputError("tensor '" + t.name + "': truncated BYTES element");
    t.strings.emplace_back(bytes.substr(at, len));
    at += len;
  }
  if (t.strings.size() != n) {
    throw InputError("tensor '" + t.name + "': " + std::to_string(t.strings.size()) +
                     " BYTES elements for shape " + shape_text(t.shape));
  }
}

std::vector<std::int64_t> parse_shape(const json& j, const std::string& name, bool allow_variable) {
  if (!j.is_array()) throw InputError("tensor '" + name + "': \"shape\" must be an array");
  std::vector<std::int64_t> shape;
  for (const json& d : j) {
    if (!d.is_number_integer()) {
      throw InputError("tensor '" + name + "': \"shape\" must hold integers");
    }
    const auto v = d.get<std::int64_t>();
    if (v < (allow_variable ? -1 : 0)) {
      throw InputError("tensor '" + name + "': dimension " + std::to_string(v) + " in its shape");
    }
    shape.push_back(v);
  }
  return shape;
}

// Parses the tensor list of a request ("inputs") or response ("outputs"). Binary parts are
// consumed from `binary` in order.
std::vector<Tensor> parse_tensors(const json& list, std::string_view& binary, const char* what) {
  if (!list.is_array()) throw InputError(std::string("\"") + what + "\" must be an array");
  std::vector<Tensor> out;
  for (const json& j : list) {
    if (!j.is_object()) throw InputError(std::string("each of \"") + what + "\" must be an object");
    Tensor t;
    if (!j.contains("name") || !j["name"].is_string()) {
      throw InputError(std::string("a tensor of \"") + what + "\" has no \"name\"");
    }
    t.name = j["name"].get<std::string>();
    if (!j.contains("datatype") || !j["datatype"].is_string()) {
      throw InputError("tensor '" + t.name + "' has no \"datatype\"");
    }
    t.datatype = parse_datatype(j["datatype"].get<std::string>());
    if (!j.contains("shape")) throw InputError("tensor '" + t.name + "' has no \"shape\"");
    t.shape = parse_shape(j["shape"], t.name, false);
    const std::size_t n = element_count(t.shape);
    if (n > kMaxElements) throw InputError("tensor '" + t.name + "' is too large");
    std::optional<std::size_t> binary_size;
    if (j.contains("parameters") && j["parameters"].is_object() &&
        j["parameters"].contains("binary_data_size")) {
      const json& b = j["parameters"]["binary_data_size"];
      if (!b.is_number_unsigned() && !(b.is_number_integer() && b.get<std::int64_t>() >= 0)) {
        throw InputError("tensor '" + t.name +
                         "': binary_data_size must be a non-negative integer");
      }
      binary_size = b.get<std::size_t>();
    }
    if (binary_size) {
      if (*binary_size > binary.size()) {
        throw InputError("tensor '" + t.name + "': binary payload truncated (" +
                         std::to_string(binary.size()) + " bytes left, binary_data_size " +
                         std::to_string(*binary_size) + ")");
      }
      parse_binary(binary.substr(0, *binary_size), t);
      binary.remove_prefix(*binary_size);
    } else {
      if (!j.contains("data")) {
        throw InputError("tensor '" + t.name + "' has neither \"data\" nor binary_data_size");
      }
      if (t.datatype == DataType::bytes) {
        flatten_strings(j["data"], t.strings, t.name);
        if (t.strings.size() != n) {
          throw InputError("tensor '" + t.name + "': " + std::to_string(t.strings.size()) +
                           " elements in \"data\" for shape " + shape_text(t.shape));
        }
      } else {
        t.raw = parse_json_data(j["data"], t.datatype, t.name);
        const std::size_t got = t.raw.size() / datatype_size(t.datatype);
        if (got != n) {
          throw InputError("tensor '" + t.name + "': " + std::to_string(got) +
                           " elements in \"data\" for shape " + shape_text(t.shape) + " (" +
                           std::to_string(n) + " expected)");
        }
      }
    }
    out.push_back(std::move(t));
  }
  return out;
}

json tensor_header(const Tensor& t) {
  return json{
      {"name", t.name}, {"datatype", std::string(datatype_name(t.datatype))}, {"shape", t.shape}};
}

// Splits a body into its JSON part and its binary tail.
std::pair<json, std::string_view> split_body(std::string_view body,
                                             std::optional<std::size_t> json_size) {
  std::size_t n = body.size();
  if (json_size) {
    if (*json_size > body.size()) {
      throw InputError(std::string(kHeaderLengthHeader) + " " + std::to_string(*json_size) +
                       " exceeds the body's " + std::to_string(body.size()) + " bytes");
    }
    n = *json_size;
  }
  json j;
  try {
    j = json::parse(body.substr(0, n));
  } catch (const json::exception& e) {
    throw InputError(std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_object()) throw InputError("the JSON body must be an object");
  return {std::move(j), body.substr(n)};
}

WireMessage finish(json& j, const std::string& binary, bool any_binary) {
  WireMessage m;
  // replace: a BYTES element that is not UTF-8 must not make encoding throw.
  m.body = j.dump(-1, ' ', false, json::error_handler_t::replace);
  if (any_binary) {
    m.json_size = m.body.size();
    m.body.reserve(m.body.size() + binary.size());
    m.body += binary;
  }
  return m;
}

void add_tensor(json& list, const Tensor& t, bool binary, std::string& tail) {
  json h = tensor_header(t);
  if (binary) {
    const std::size_t before = tail.size();
    if (t.datatype == DataType::bytes) {
      tail += binary_of(t);
    } else {
      // Appended in place: these tensors are megabytes, a temporary copy would cost as much.
      tail.append(reinterpret_cast<const char*>(t.raw.data()), t.raw.size());
    }
    h["parameters"] = {{"binary_data_size", tail.size() - before}};
  } else {
    h["data"] = data_json(t);
  }
  list.push_back(std::move(h));
}

std::vector<TensorMetadata> parse_metadata_list(const json& j, const char* what) {
  std::vector<TensorMetadata> out;
  if (!j.contains(what)) return out;
  if (!j[what].is_array()) throw InputError(std::string("metadata \"") + what + "\" is not a list");
  for (const json& e : j[what]) {
    if (!e.is_object() || !e.contains("name") || !e["name"].is_string() ||
        !e.contains("datatype") || !e["datatype"].is_string() || !e.contains("shape")) {
      throw InputError(std::string("metadata \"") + what +
                       "\": each entry needs name, datatype and shape");
    }
    TensorMetadata m;
    m.name = e["name"].get<std::string>();
    m.datatype = parse_datatype(e["datatype"].get<std::string>());
    m.shape = parse_shape(e["shape"], m.name, true);
    m.optional = e.value("optional", false);
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace

WireMessage encode_request(const InferRequest& request, bool binary_inputs) {
  json j;
  if (!request.id.empty()) j["id"] = request.id;
  json inputs = json::array();
  std::string tail;
  if (binary_inputs) {
    std::size_t n = 0;
    for (const Tensor& t : request.inputs) n += t.raw.size();
    tail.reserve(n);
  }
  for (const Tensor& t : request.inputs) add_tensor(inputs, t, binary_inputs, tail);
  j["inputs"] = std::move(inputs);
  if (!request.outputs.empty()) {
    json outs = json::array();
    for (const RequestedOutput& o : request.outputs) {
      json e = {{"name", o.name}};
      if (o.binary) e["parameters"] = {{"binary_data", true}};
      outs.push_back(std::move(e));
    }
    j["outputs"] = std::move(outs);
  }
  if (request.binary_output) j["parameters"] = {{"binary_data_output", true}};
  return finish(j, tail, binary_inputs && !request.inputs.empty());
}

InferRequest decode_request(std::string_view body, std::optional<std::size_t> json_size) {
  auto [j, binary] = split_body(body, json_size);
  InferRequest r;
  if (j.contains("id")) {
    if (!j["id"].is_string()) throw InputError("\"id\" must be a string");
    r.id = j["id"].get<std::string>();
  }
  if (!j.contains("inputs")) throw InputError("the request has no \"inputs\"");
  r.inputs = parse_tensors(j["inputs"], binary, "inputs");
  if (!binary.empty()) {
    throw InputError(std::to_string(binary.size()) +
                     " bytes after the last binary tensor (binary_data_size too small?)");
  }
  for (std::size_t a = 0; a < r.inputs.size(); ++a) {
    for (std::size_t b = a + 1; b < r.inputs.size(); ++b) {
      if (r.inputs[a].name == r.inputs[b].name) {
        throw InputError("input '" + r.inputs[a].name + "' is given twice");
      }
    }
  }
  if (j.contains("outputs")) {
    if (!j["outputs"].is_array()) throw InputError("\"outputs\" must be an array");
    for (const json& o : j["outputs"]) {
      if (!o.is_object() || !o.contains("name") || !o["name"].is_string()) {
        throw InputError("each requested output needs a \"name\"");
      }
      RequestedOutput ro{o["name"].get<std::string>(), false};
      if (o.contains("parameters") && o["parameters"].is_object()) {
        ro.binary = o["parameters"].value("binary_data", false);
      }
      r.outputs.push_back(std::move(ro));
    }
  }
  if (j.contains("parameters") && j["parameters"].is_object()) {
    const json& p = j["parameters"];
    if (p.contains("binary_data_output") && p["binary_data_output"].is_boolean()) {
      r.binary_output = p["binary_data_output"].get<bool>();
    }
  }
  return r;
}

WireMessage encode_response(const InferResponse& response, std::span<const bool> binary) {
  json j;
  j["model_name"] = response.model_name;
  if (!response.model_version.empty()) j["model_version"] = response.model_version;
  if (!response.id.empty()) j["id"] = response.id;
  json outs = json::array();
  std::string tail;
  std::size_t bytes = 0;
  for (const Tensor& t : response.outputs) bytes += t.raw.size();
  tail.reserve(bytes);
  bool any = false;
  for (std::size_t i = 0; i < response.outputs.size(); ++i) {
    const bool b = i < binary.size() && binary[i];
    any = any || b;
    add_tensor(outs, response.outputs[i], b, tail);
  }
  j["outputs"] = std::move(outs);
  return finish(j, tail, any);
}

InferResponse decode_response(std::string_view body, std::optional<std::size_t> json_size) {
  auto [j, binary] = split_body(body, json_size);
  InferResponse r;
  if (j.contains("error") && !j.contains("outputs")) {
    throw InputError("the response is an error: " + j["error"].dump());
  }
  r.model_name = j.value("model_name", std::string{});
  if (j.contains("model_version") && j["model_version"].is_string()) {
    r.model_version = j["model_version"].get<std::string>();
  }
  if (j.contains("id") && j["id"].is_string()) r.id = j["id"].get<std::string>();
  if (!j.contains("outputs")) throw InputError("the response has no \"outputs\"");
  r.outputs = parse_tensors(j["outputs"], binary, "outputs");
  if (!binary.empty()) {
    throw InputError(std::to_string(binary.size()) + " bytes after the last binary tensor");
  }
  return r;
}

bool wants_binary(const InferRequest& request, std::string_view name) {
  for (const RequestedOutput& o : request.outputs) {
    if (o.name == name) return o.binary || request.binary_output;
  }
  return request.binary_output;
}

const Tensor* find_tensor(std::span<const Tensor> tensors, std::string_view name) {
  for (const Tensor& t : tensors) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

std::string encode_metadata(const ModelMetadata& m) {
  auto list = [](const std::vector<TensorMetadata>& v) {
    json arr = json::array();
    for (const TensorMetadata& t : v) {
      json e = {{"name", t.name},
                {"datatype", std::string(datatype_name(t.datatype))},
                {"shape", t.shape}};
      if (t.optional) e["optional"] = true;
      arr.push_back(std::move(e));
    }
    return arr;
  };
  json j = {{"name", m.name},
            {"versions", m.versions},
            {"platform", m.platform},
            {"inputs", list(m.inputs)},
            {"outputs", list(m.outputs)}};
  if (m.downsampling_factor) j["parameters"] = {{"downsampling_factor", *m.downsampling_factor}};
  return j.dump();
}

ModelMetadata decode_metadata(std::string_view body) {
  json j;
  try {
    j = json::parse(body);
  } catch (const json::exception& e) {
    throw InputError(std::string("malformed metadata JSON: ") + e.what());
  }
  if (!j.is_object() || !j.contains("name") || !j["name"].is_string()) {
    throw InputError("model metadata without a \"name\"");
  }
  ModelMetadata m;
  m.name = j["name"].get<std::string>();
  if (j.contains("versions") && j["versions"].is_array()) {
    for (const json& v : j["versions"]) {
      if (v.is_string()) m.versions.push_back(v.get<std::string>());
    }
  }
  if (j.contains("platform") && j["platform"].is_string()) {
    m.platform = j["platform"].get<std::string>();
  }
  m.inputs = parse_metadata_list(j, "inputs");
  m.outputs = parse_metadata_list(j, "outputs");
  if (j.contains("parameters") && j["parameters"].is_object()) {
    const json& p = j["parameters"];
    if (p.contains("downsampling_factor") && p["downsampling_factor"].is_number_integer()) {
      m.downsampling_factor = p["downsampling_factor"].get<int>();
    }
  }
  return m;
}

std::string encode_error(std::string_view message) {
  return json{{"error", std::string(message)}}.dump(-1, ' ', false, json::error_handler_t::replace);
}

std::string decode_error(std::string_view body) {
  try {
    const json j = json::parse(body);
    if (j.is_object() && j.contains("error")) {
      return j["error"].is_string() ? j["error"].get<std::string>() : j["error"].dump();
    }
  } catch (const json::exception&) {
  }
  std::string s(body.substr(0, 300));
  if (s.empty()) return "(empty body)";
  return s;
}

}  // namespace e3d::oip
