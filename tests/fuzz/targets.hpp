#pragma once
// Fuzz targets (issue 20): the entry points shared by the libFuzzer programs (-DELEVATE3D_FUZZ=ON,
// clang, ASan + UBSan; scripts/fuzz builds and runs them) and by the CTest replay of
// tests/fuzz_corpus/<target>/ through the normal build (replay_test.cpp).
//
// Each run_<target> feeds one input to the code under test and lets e3d::Error through. The
// contract checked: an input is either accepted or refused with an e3d::Error (InputError,
// IoError, ...); any other exception, a crash, a sanitizer report or a broken invariant (a
// config that does not read back as written, a server reply of 500) is a finding.
//
// Model inputs may carry the files a model refers to: the input is split at lines
// "--8<-- NAME" (NAME: letters, digits, '_', '-', '.', not starting with '.', at most 32), the
// first part being the model and each later part the file NAME beside it (m.bin, m.mtl,
// tex.png, ...), all written to a fresh scratch folder per run.

#include <cstdint>
#include <span>
#include <string_view>

namespace e3d::fuzz {

// glTF: a .glb when the input starts with "glTF", else a .gltf (JSON).
void run_gltf(std::span<const std::uint8_t> input);
// OBJ (+ MTL and textures as extra parts).
void run_obj(std::span<const std::uint8_t> input);
// PLY, ASCII or binary (+ its TextureFile).
void run_ply(std::span<const std::uint8_t> input);
// A texture as the model readers decode it (io_detail::decode_texture: header check, then
// OpenCV's imdecode), and read_image_header alone.
void run_image(std::span<const std::uint8_t> input);
// The Open Inference Protocol request path of `serve`: oip::decode_request and
// ModelServer::handle. Byte 0 picks the route and model (low 3 bits) and whether the next 4
// bytes are an Inference-Header-Content-Length (bit 3); the rest is the body.
void run_oip(std::span<const std::uint8_t> input);
// The refine configuration: YAML (parse_config_yaml), then each line after a line
// "--8<-- set" as a --set override (apply_override), then validate_config; the config must read
// back from config_to_yaml as the same text.
void run_config(std::span<const std::uint8_t> input);

}  // namespace e3d::fuzz
