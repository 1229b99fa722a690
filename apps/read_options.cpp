// The options of every command that reads models (io/mesh_io.hpp's ReadOptions), registered in
// one place so that info, render, degrade, refine, eval and benchmark spell them alike.
#include <string>

#include "apps/commands.hpp"
#include "core/image.hpp"

namespace e3d::cli {

void add_read_options(CLI::App& app, ReadOptions& options, const std::string& why_max_faces) {
  app.add_flag(
      "--allow-external-files", options.allow_external_files,
      "Follow the model's references to files outside its folder (absolute paths, '..', "
      "symbolic links out, URI schemes other than data:). Off by default: a model is "
      "untrusted input, and its buffers, MTL and textures are read only inside its folder");
  app.add_option("--max-faces", options.limits.max_faces,
                 "Refuse models with more triangles (and more than three vertices per triangle) "
                 "before reading them into memory" +
                     (why_max_faces.empty() ? std::string() : " (" + why_max_faces + ")"))
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-texture-pixels", options.limits.max_texture_pixels,
                 "Refuse textures whose header declares more pixels (width x height), before "
                 "decoding them; at most " +
                     std::to_string(Image::kMaxPixels))
      ->capture_default_str()
      ->check(CLI::Range(std::size_t{1}, Image::kMaxPixels));
}

}  // namespace e3d::cli
