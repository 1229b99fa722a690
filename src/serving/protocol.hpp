#pragma once
// The Open Inference Protocol (KServe "v2" REST, as served by NVIDIA Triton, KServe and others),
// the message layer only: tensors, inference requests and responses in their JSON form and in
// the binary tensor extension, model metadata, and error bodies. No HTTP here (client.hpp and
// transport.hpp carry the bytes); everything is a pure function of its input, so that it is tested
// against recorded protocol examples.
//
// JSON form (POST /v2/models/{name}/infer):
//   {"id": "...", "inputs": [{"name": "x", "datatype": "FP32", "shape": [1, 2],
//                             "data": [1.0, 2.0]}],
//    "outputs": [{"name": "y"}]}
//   → {"model_name": "m", "model_version": "1", "id": "...",
//      "outputs": [{"name": "y", "datatype": "FP32", "shape": [1, 2], "data": [...]}]}
// "data" is the row-major flattened tensor (nested arrays are accepted and flattened); BYTES
// elements are JSON strings.
// Binary extension: a tensor carries "parameters": {"binary_data_size": n} instead of "data", and
// its n raw little-endian bytes follow the JSON text, in the order the tensors are listed (BYTES
// elements as a 4-byte little-endian length then the bytes). The HTTP header
// `Inference-Header-Content-Length` gives the JSON text's length; without it the body is JSON.
// Requests ask for binary outputs with "parameters": {"binary_data": true} on a requested output
// or "parameters": {"binary_data_output": true} at the request level.
// Errors: any non-2xx answer has the body {"error": "<message>"}.
//
// Decoding functions throw InputError with a message naming the tensor and what is wrong
// (malformed JSON, unknown datatype, data size that does not match the shape, truncated binary
// payload); the server answers those with 400, the client turns them into BackendError.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace e3d::oip {

// The protocol's tensor datatypes (all but BF16). FP16 is stored and converted to float on read.
enum class DataType {
  fp32,
  fp64,
  fp16,
  int8,
  int16,
  int32,
  int64,
  uint8,
  uint16,
  uint32,
  uint64,
  boolean,
  bytes
};

// "FP32", "FP64", "FP16", "INT8", …, "UINT64", "BOOL", "BYTES".
[[nodiscard]] std::string_view datatype_name(DataType type);
// Throws InputError for any other name (listing the accepted ones).
[[nodiscard]] DataType parse_datatype(std::string_view name);
// Bytes per element; 0 for BYTES (variable length).
[[nodiscard]] std::size_t datatype_size(DataType type);

// Product of the dimensions. Throws InputError for a negative dimension or an overflowing product.
[[nodiscard]] std::size_t element_count(std::span<const std::int64_t> shape);

// "[1, 3, 64, 64]".
[[nodiscard]] std::string shape_text(std::span<const std::int64_t> shape);

// One tensor. Numeric data is held as raw little-endian bytes (exactly what the binary extension
// carries, so binary round trips are bit-exact); BYTES tensors hold their elements in `strings`.
struct Tensor {
  std::string name;
  DataType datatype = DataType::fp32;
  std::vector<std::int64_t> shape;
  std::vector<unsigned char> raw;    // numeric: element_count(shape) · datatype_size bytes
  std::vector<std::string> strings;  // BYTES: element_count(shape) elements
};

// An FP32 tensor. Throws InputError when values.size() ≠ element_count(shape).
[[nodiscard]] Tensor fp32_tensor(std::string name, std::vector<std::int64_t> shape,
                                 std::span<const float> values);
// A BYTES tensor of shape [values.size()].
[[nodiscard]] Tensor bytes_tensor(std::string name, std::vector<std::string> values);
// The tensor's values as float32 (the other numeric types are converted). Throws InputError for a
// BYTES tensor.
[[nodiscard]] std::vector<float> to_float(const Tensor& tensor);

struct RequestedOutput {
  std::string name;
  bool binary = false;  // "parameters": {"binary_data": true}
};

struct InferRequest {
  std::string id;  // optional; echoed in the response
  std::vector<Tensor> inputs;
  std::vector<RequestedOutput> outputs;  // empty: all outputs
  bool binary_output = false;            // request-level "binary_data_output"
};

struct InferResponse {
  std::string model_name;
  std::string model_version;
  std::string id;
  std::vector<Tensor> outputs;
};

// A message on the wire: the body and, for the binary extension, the length of its JSON part
// (the value of the Inference-Header-Content-Length header; absent for pure JSON).
struct WireMessage {
  std::string body;
  std::optional<std::size_t> json_size;
};

// The header that carries WireMessage::json_size.
inline constexpr std::string_view kHeaderLengthHeader = "Inference-Header-Content-Length";

// Encodes a request. binary_inputs: every input in the binary extension (else all in JSON).
[[nodiscard]] WireMessage encode_request(const InferRequest& request, bool binary_inputs);
// Decodes a request. json_size: the header's value when present. Throws InputError.
[[nodiscard]] InferRequest decode_request(std::string_view body,
                                          std::optional<std::size_t> json_size);

// Encodes a response; outputs[i] goes binary when binary[i] is true (binary may be empty: all
// JSON).
[[nodiscard]] WireMessage encode_response(const InferResponse& response,
                                          std::span<const bool> binary = {});
// Decodes a response. Throws InputError.
[[nodiscard]] InferResponse decode_response(std::string_view body,
                                            std::optional<std::size_t> json_size);

// Whether output `name` of `request` should be sent in binary: its own "binary_data" when the
// request lists it, else the request-level flag.
[[nodiscard]] bool wants_binary(const InferRequest& request, std::string_view name);

// The tensor named `name`, or nullptr.
[[nodiscard]] const Tensor* find_tensor(std::span<const Tensor> tensors, std::string_view name);

// Model metadata (GET /v2/models/{name}). A dimension of −1 is variable. `optional` marks an
// input the model accepts but does not require (this project's extension, written as
// "optional": true, which other servers omit; absent means required).
struct TensorMetadata {
  std::string name;
  DataType datatype = DataType::fp32;
  std::vector<std::int64_t> shape;
  bool optional = false;
};

struct ModelMetadata {
  std::string name;
  std::vector<std::string> versions;
  std::string platform;
  std::vector<TensorMetadata> inputs;
  std::vector<TensorMetadata> outputs;
  // Extension: image pixels per latent pixel of a codec model ("parameters":
  // {"downsampling_factor": f}); absent on servers that do not know it.
  std::optional<int> downsampling_factor;
};

[[nodiscard]] std::string encode_metadata(const ModelMetadata& metadata);
// Throws InputError for malformed metadata.
[[nodiscard]] ModelMetadata decode_metadata(std::string_view body);

// Whether shape `actual` fits the declared shape (same rank; −1 matches any dimension ≥ 0).
[[nodiscard]] bool shape_matches(std::span<const std::int64_t> declared,
                                 std::span<const std::int64_t> actual);

// {"error": message}.
[[nodiscard]] std::string encode_error(std::string_view message);
// The message of an error body; the body itself (shortened to 300 bytes) when it is not one.
[[nodiscard]] std::string decode_error(std::string_view body);

}  // namespace e3d::oip
