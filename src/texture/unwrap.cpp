#include "texture/unwrap.hpp"

#include <chrono>
#include <string>

#include "core/error.hpp"
#include "core/transform.hpp"
#include "texture/mesh_color.hpp"

namespace e3d {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

Mesh unwrap_mesh(const Mesh& input, const UnwrapOptions& options, UnwrapStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  if (input.faces.empty()) throw InputError("unwrap: the mesh has no faces");
  if (options.faces < 0) {
    throw InputError("unwrap: --faces must be ≥ 0 (0 keeps every face), got " +
                     std::to_string(options.faces));
  }
  if (options.texture_size < 16 || options.texture_size > 16384) {
    throw InputError("unwrap: --texture-size must be 16..16384, got " +
                     std::to_string(options.texture_size));
  }
  if (options.gutter < 0 || options.padding_passes < 0) {
    throw InputError("unwrap: the gutter and the padding passes must be ≥ 0");
  }
  UnwrapStats s;
  s.faces_in = static_cast<std::int64_t>(input.faces.size());
  if (options.step_started) options.step_started("index");
  Mesh unit = input;
  const Similarity to_unit = normalize_mesh(unit);
  const MeshColorSource source(unit);
  s.seconds_index = seconds_since(start);

  ExportOptions eo;
  eo.export_faces = options.faces > 0 ? options.faces : s.faces_in;
  eo.atlas.resolution = options.texture_size;
  eo.atlas.gutter = options.gutter;
  eo.bake.resolution = options.texture_size;
  eo.bake.padding_passes = options.padding_passes;
  eo.step_started = options.step_started;
  Mesh out = make_export_mesh(unit, source, to_unit.inverse(), eo, &s.export_stats);
  s.seconds_total = seconds_since(start);
  if (stats != nullptr) *stats = s;
  return out;
}

}  // namespace e3d
