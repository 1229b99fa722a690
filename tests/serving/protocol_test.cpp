// The Open Inference Protocol message layer (serving/protocol.hpp, issue 8), against
// request/response examples written from the KServe v2 protocol document and Triton's binary
// tensor data extension (their examples use UINT32 and BOOL inputs), plus round trips.

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "core/error.hpp"
#include "serving/protocol.hpp"

namespace e3d {
namespace {

using namespace oip;

// KServe v2 "Inference Request JSON Object" example (the spec's input1 says shape [3] with one
// value; the recorded form here has the consistent three).
constexpr const char* kSpecRequest = R"({
  "id" : "42",
  "inputs" : [
    { "name" : "input0", "shape" : [ 2, 2 ], "datatype" : "UINT32", "data" : [ 1, 2, 3, 4 ] },
    { "name" : "input1", "shape" : [ 3 ], "datatype" : "BOOL", "data" : [ true, false, true ] }
  ],
  "outputs" : [ { "name" : "output0" } ]
})";

// The spec's response example.
constexpr const char* kSpecResponse = R"({
  "model_name" : "mymodel",
  "id" : "42",
  "outputs" : [
    { "name" : "output0", "shape" : [ 3, 2 ], "datatype" : "FP32",
      "data" : [ 1.0, 1.1, 2.0, 2.1, 3.0, 3.1 ] }
  ]
})";

std::vector<float> floats(const Tensor& t) { return to_float(t); }

TEST(OipProtocol, DecodesTheSpecJsonRequest) {
  const InferRequest r = decode_request(kSpecRequest, std::nullopt);
  EXPECT_EQ(r.id, "42");
  ASSERT_EQ(r.inputs.size(), 2u);
  EXPECT_EQ(r.inputs[0].name, "input0");
  EXPECT_EQ(r.inputs[0].datatype, DataType::uint32);
  EXPECT_EQ(r.inputs[0].shape, (std::vector<std::int64_t>{2, 2}));
  EXPECT_EQ(floats(r.inputs[0]), (std::vector<float>{1, 2, 3, 4}));
  ASSERT_EQ(r.inputs[0].raw.size(), 16u);  // 4 × UINT32, little-endian
  EXPECT_EQ(r.inputs[0].raw[4], 2);
  EXPECT_EQ(r.inputs[1].datatype, DataType::boolean);
  EXPECT_EQ(floats(r.inputs[1]), (std::vector<float>{1, 0, 1}));
  ASSERT_EQ(r.outputs.size(), 1u);
  EXPECT_EQ(r.outputs[0].name, "output0");
  EXPECT_FALSE(r.outputs[0].binary);
  EXPECT_FALSE(wants_binary(r, "output0"));
}

TEST(OipProtocol, DecodesTheSpecJsonResponse) {
  const InferResponse r = decode_response(kSpecResponse, std::nullopt);
  EXPECT_EQ(r.model_name, "mymodel");
  EXPECT_EQ(r.id, "42");
  ASSERT_EQ(r.outputs.size(), 1u);
  EXPECT_EQ(r.outputs[0].shape, (std::vector<std::int64_t>{3, 2}));
  const std::vector<float> v = floats(r.outputs[0]);
  ASSERT_EQ(v.size(), 6u);
  EXPECT_FLOAT_EQ(v[1], 1.1f);
  EXPECT_FLOAT_EQ(v[5], 3.1f);
}

TEST(OipProtocol, NestedDataIsFlattenedRowMajor) {
  const InferRequest r = decode_request(
      R"({"inputs":[{"name":"x","datatype":"FP32","shape":[2,2],"data":[[1,2],[3,4]]}]})",
      std::nullopt);
  EXPECT_EQ(floats(r.inputs[0]), (std::vector<float>{1, 2, 3, 4}));
}

// Triton's binary extension example: input0 UINT32 [2,2] (16 bytes) and input1 BOOL [3] (3 bytes)
// after the JSON header; output0 asked in binary, output1 in JSON.
TEST(OipProtocol, DecodesTheBinaryExtensionExample) {
  const std::string header = R"({"inputs":[
    {"name":"input0","shape":[2,2],"datatype":"UINT32","parameters":{"binary_data_size":16}},
    {"name":"input1","shape":[3],"datatype":"BOOL","parameters":{"binary_data_size":3}}],
    "outputs":[{"name":"output0","parameters":{"binary_data":true}},{"name":"output1"}]})";
  std::string body = header;
  const std::uint32_t u[4] = {1, 2, 3, 0xdeadbeefu};
  body.append(reinterpret_cast<const char*>(u), 16);
  body += std::string("\x01\x00\x01", 3);
  const InferRequest r = decode_request(body, header.size());
  ASSERT_EQ(r.inputs.size(), 2u);
  std::uint32_t back[4];
  std::memcpy(back, r.inputs[0].raw.data(), 16);
  EXPECT_EQ(back[3], 0xdeadbeefu);
  EXPECT_EQ(floats(r.inputs[1]), (std::vector<float>{1, 0, 1}));
  EXPECT_TRUE(wants_binary(r, "output0"));
  EXPECT_FALSE(wants_binary(r, "output1"));
  // A request-level binary_data_output makes every output binary.
  const InferRequest all =
      decode_request(R"({"inputs":[],"parameters":{"binary_data_output":true}})", std::nullopt);
  EXPECT_TRUE(wants_binary(all, "anything"));
}

TEST(OipProtocol, BinaryResponseMixesBinaryAndJsonOutputs) {
  // The extension's response example: output0 FP32 [3,2] binary (24 bytes), output1 in JSON.
  InferResponse r;
  r.model_name = "mymodel";
  const float o0[6] = {1.0f, 1.1f, 2.0f, 2.1f, 3.0f, 3.1f};
  const float o1[4] = {10, 11, 12, 13};
  r.outputs.push_back(fp32_tensor("output0", {3, 2}, o0));
  r.outputs.push_back(fp32_tensor("output1", {2, 2}, o1));
  const bool flags[2] = {true, false};
  const WireMessage w = encode_response(r, flags);
  ASSERT_TRUE(w.json_size.has_value());
  EXPECT_EQ(w.body.size(), *w.json_size + 24);
  const std::string json = w.body.substr(0, *w.json_size);
  EXPECT_NE(json.find(R"("binary_data_size":24)"), std::string::npos) << json;
  EXPECT_NE(json.find(R"("data":[10.0,11.0,12.0,13.0])"), std::string::npos) << json;
  const InferResponse back = decode_response(w.body, w.json_size);
  EXPECT_EQ(floats(back.outputs[0]), std::vector<float>(o0, o0 + 6));
  EXPECT_EQ(floats(back.outputs[1]), std::vector<float>(o1, o1 + 4));
}

TEST(OipProtocol, Fp32RoundTripsBitExactlyInJsonAndBinary) {
  std::vector<float> v = {0.1f, -1.0f / 3.0f, 1e-30f, 3.4e38f, -0.0f, 16777217.0f, 1.17549435e-38f};
  for (int i = 0; i < 100; ++i) v.push_back(std::sin(0.37f * i) * std::pow(10.0f, i % 7 - 3));
  InferRequest r;
  r.id = "x";
  r.inputs.push_back(fp32_tensor("t", {1, static_cast<std::int64_t>(v.size())}, v));
  r.inputs.push_back(bytes_tensor("p", {"a prompt", std::string("\0\x01", 2)}));
  for (bool binary : {false, true}) {
    InferRequest rr = r;
    if (!binary) rr.inputs.pop_back();  // non-UTF-8 BYTES travel in binary only
    const WireMessage w = encode_request(rr, binary);
    EXPECT_EQ(w.json_size.has_value(), binary);
    const InferRequest back = decode_request(w.body, w.json_size);
    const std::vector<float> got = floats(back.inputs[0]);
    ASSERT_EQ(got.size(), v.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
      EXPECT_EQ(std::memcmp(&got[i], &v[i], 4), 0) << "element " << i << " binary " << binary;
    }
    if (binary) {
      EXPECT_EQ(back.inputs[1].strings, r.inputs[1].strings);
    }
  }
}

TEST(OipProtocol, Fp16AndInt64AreReadAsFloats) {
  const InferRequest r = decode_request(
      R"({"inputs":[{"name":"h","datatype":"FP16","shape":[3],"data":[1.5,-2,0.25]},
                    {"name":"i","datatype":"INT64","shape":[2],"data":[-7,9]}]})",
      std::nullopt);
  EXPECT_EQ(floats(r.inputs[0]), (std::vector<float>{1.5f, -2.0f, 0.25f}));
  EXPECT_EQ(floats(r.inputs[1]), (std::vector<float>{-7, 9}));
}

TEST(OipProtocol, MalformedMessagesThrowInputErrorNamingTheProblem) {
  auto message = [](const std::string& body, std::optional<std::size_t> n = std::nullopt) {
    try {
      (void)decode_request(body, n);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("{bad").find("malformed JSON"), std::string::npos);
  EXPECT_NE(message("[]").find("object"), std::string::npos);
  EXPECT_NE(message(R"({"id":"1"})").find("no \"inputs\""), std::string::npos);
  EXPECT_NE(message(R"({"inputs":[{"name":"x","datatype":"FP8","shape":[1],"data":[1]}]})")
                .find("unsupported datatype 'FP8'"),
            std::string::npos);
  EXPECT_NE(message(R"({"inputs":[{"name":"x","datatype":"FP32","shape":[2,2],"data":[1,2,3]}]})")
                .find("3 elements in \"data\" for shape [2, 2]"),
            std::string::npos);
  EXPECT_NE(message(R"({"inputs":[{"name":"x","datatype":"FP32","shape":[-2],"data":[]}]})")
                .find("dimension -2"),
            std::string::npos);
  EXPECT_NE(message(R"({"inputs":[{"name":"x","datatype":"FP32","shape":[1],"data":["a"]}]})")
                .find("non-numeric"),
            std::string::npos);
  // Truncated binary payload: 8 bytes declared, 5 present.
  const std::string h =
      R"({"inputs":[{"name":"x","datatype":"FP32","shape":[2],"parameters":{"binary_data_size":8}}]})";
  EXPECT_NE(message(h + "12345", h.size()).find("truncated"), std::string::npos);
  // binary_data_size that disagrees with the shape.
  const std::string h2 =
      R"({"inputs":[{"name":"x","datatype":"FP32","shape":[3],"parameters":{"binary_data_size":8}}]})";
  EXPECT_NE(message(h2 + "12345678", h2.size()).find("does not match shape [3]"),
            std::string::npos);
  // A header length beyond the body.
  EXPECT_NE(message("{}", 10).find("exceeds"), std::string::npos);
  // Trailing bytes nobody claimed.
  const std::string h3 = R"({"inputs":[]})";
  EXPECT_NE(message(h3 + "xx", h3.size()).find("2 bytes after"), std::string::npos);
  // A name given twice.
  EXPECT_NE(message(R"({"inputs":[{"name":"x","datatype":"FP32","shape":[1],"data":[1]},
                                   {"name":"x","datatype":"FP32","shape":[1],"data":[1]}]})")
                .find("given twice"),
            std::string::npos);
  // An overflowing shape is refused before any allocation.
  EXPECT_NE(message(R"({"inputs":[{"name":"x","datatype":"FP32",
                        "shape":[4294967296,4294967296],"data":[]}]})")
                .find("too large"),
            std::string::npos);
}

TEST(OipProtocol, ErrorBodies) {
  EXPECT_EQ(encode_error("model 'x' failed"), R"({"error":"model 'x' failed"})");
  EXPECT_EQ(decode_error(R"({"error" : "unknown model 'm'"})"), "unknown model 'm'");
  EXPECT_EQ(decode_error("plain text from a proxy"), "plain text from a proxy");
  EXPECT_EQ(decode_error(""), "(empty body)");
  EXPECT_THROW((void)decode_response(R"({"error":"boom"})", std::nullopt), InputError);
}

TEST(OipProtocol, MetadataRoundTripAndShapeMatching) {
  // The spec's model metadata response form.
  const ModelMetadata m = decode_metadata(R"({
    "name" : "mymodel", "versions" : ["1", "2"], "platform" : "onnxruntime_onnx",
    "inputs" : [ { "name" : "x", "datatype" : "FP32", "shape" : [ -1, 3, 224, 224 ] } ],
    "outputs" : [ { "name" : "y", "datatype" : "FP32", "shape" : [ -1, 1000 ] } ] })");
  EXPECT_EQ(m.name, "mymodel");
  EXPECT_EQ(m.versions.size(), 2u);
  EXPECT_EQ(m.platform, "onnxruntime_onnx");
  EXPECT_FALSE(m.inputs[0].optional);
  EXPECT_FALSE(m.downsampling_factor.has_value());
  const std::vector<std::int64_t> ok = {5, 3, 224, 224};
  const std::vector<std::int64_t> bad = {5, 3, 224, 225};
  const std::vector<std::int64_t> rank = {3, 224, 224};
  EXPECT_TRUE(shape_matches(m.inputs[0].shape, ok));
  EXPECT_FALSE(shape_matches(m.inputs[0].shape, bad));
  EXPECT_FALSE(shape_matches(m.inputs[0].shape, rank));
  ModelMetadata e = m;
  e.inputs[0].optional = true;
  e.downsampling_factor = 8;
  const ModelMetadata back = decode_metadata(encode_metadata(e));
  EXPECT_TRUE(back.inputs[0].optional);
  EXPECT_EQ(back.downsampling_factor, 8);
  EXPECT_EQ(back.inputs[0].shape, m.inputs[0].shape);
}

}  // namespace
}  // namespace e3d
