// `elevate3d integrate`: a view-space normal map → depth map (and surface) by regularized
// bilateral normal integration (geometry/bini.hpp; DESIGN.md section 6), as a tool of its own so
// that the integration can be checked and used outside the refinement loop.
//
// Normal maps. PNG (8 or 16 bit) or any other integer format read_image decodes: n = 2c − 1 per
// channel, renormalized (DESIGN.md section 2 stores normals as (n + 1) / 2). An .exr file holds
// the normals themselves (e.g. `elevate3d render --all-layers` view_NN_normal.exr), renormalized.
// Conventions (--convention):
//   e3d      DESIGN.md section 2: R = x right, G = y up, B = z toward the camera.
//   bini     BiNI's own statement of its input: Cao et al.'s reference code loads the PNG in RGB
//            order, n = 2c − 1, in its "normal coordinates" (the paper's Fig. 1a): x right, y up,
//            z toward the viewer. Those are e3d's axes, so `bini` is an alias, there to let a user
//            say where a map comes from; the output is identical (tests/apps).
//   directx  G flipped (y down), the "DirectX" normal maps of game engines: n_y = −(2G − 1).
// Mask. --mask PNG: pixels > 0.5 (grey, or the luma of RGB). Without it: every pixel that is not
// background, the background being what `elevate3d render` and common tools write there: colour
// white (1, 1, 1) or black (0, 0, 0) (neither encodes a visible unit normal), a zero-length
// normal (EXR zeros, mid-grey PNG), or alpha < 0.5 when the file has alpha.
// Units. With --camera cameras.json --view N (written by `elevate3d render` or a refine run, or a
// run's views.json or directory: core/camera_json.hpp), the pixel size is
// the camera's: depth in world units of the rendered (normalized) frame, the --mesh in that frame,
// the same world as cameras.json's cameras. Otherwise depth = pixel units × --pixel-size S
// (default 1), and the --mesh is in view coordinates: x right, y up, z toward the viewer
// (z = −depth), pixel centres at x = (c + 0.5 − W/2)·S, y = (H/2 − r − 0.5)·S. The --prior is
// in the output's units. The mesh holds every integrated pixel (patch_mesh of the mask, not only
// the pixels the reliability filter keeps; --weights DIR writes that filter as filter_mask.png).
// Outputs are computed first and written atomically; one that names an input is refused. Progress
// (outer iteration, energy, CG iterations) goes to stderr unless --quiet. A solver that does not
// converge within --max-iterations is a SolverError: exit 1, nothing written.

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "apps/commands.hpp"
#include "core/camera.hpp"
#include "core/camera_json.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "geometry/bini.hpp"
#include "geometry/reliability_filter.hpp"
#include "geometry/unproject.hpp"
#include "io/mesh_io.hpp"

namespace e3d::cli {

namespace {

namespace fs = std::filesystem;

struct IntegrateArgs {
  std::string normals;
  std::string mask;
  std::string prior;
  std::string kept;
  std::string output;
  std::string mesh;
  std::string weights;
  std::string camera;
  std::optional<int> view;
  std::optional<double> pixel_size;
  std::string convention = "e3d";
  double lambda1 = 0.008;
  double lambda2 = 0.1;
  double k = 1.0;
  int max_iterations = 150;
  bool quiet = false;
};

std::string lower_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

std::string size_text(const Image& im) {
  return std::to_string(im.width()) + "×" + std::to_string(im.height());
}

// A single-channel layer of the normal map's size: masks (> 0.5) and the prior.
Image read_layer(const std::string& path, const char* flag, const Image& like, bool as_mask) {
  Image im = read_image(path);
  if (im.height() != like.height() || im.width() != like.width()) {
    throw InputError(std::string(flag) + " '" + path + "' is " + size_text(im) +
                     ", the normal map " + size_text(like) + "; give a layer of the same size");
  }
  if (!as_mask) {
    if (im.channels() != 1) {
      throw InputError(std::string(flag) + " '" + path + "' has " + std::to_string(im.channels()) +
                       " channels; a depth map has one (an EXR such as view_NN_depth.exr)");
    }
    return im;
  }
  im = convert_channels(im, 1);
  for (float& v : im.data()) v = v > 0.5f ? 1.0f : 0.0f;
  return im;
}

// Decodes the normal map into unit view-space normals (DESIGN.md section 2) and the default mask
// (the file header's "Mask"). Zero-length normals stay zero (they are background by default).
struct DecodedNormals {
  Image normals;  // H×W×3
  Image mask;     // H×W×1, 1 where the pixel is not background
};

DecodedNormals decode_normals(const std::string& path, const std::string& convention) {
  const Image raw = read_image(path);
  if (raw.channels() != 3 && raw.channels() != 4) {
    throw InputError("normal map '" + path + "' has " + std::to_string(raw.channels()) +
                     " channel(s); a normal map is RGB (x, y, z)");
  }
  if (raw.height() < 2 || raw.width() < 2) {
    throw InputError("normal map '" + path + "' is " + size_text(raw) +
                     "; integration needs at least 2×2 pixels");
  }
  const bool encoded = lower_extension(path) != ".exr";
  const float flip_y = convention == "directx" ? -1.0f : 1.0f;
  const int h = raw.height(), w = raw.width();
  DecodedNormals d{Image(h, w, 3), Image(h, w, 1)};
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float* c = raw.pixel(y, x);
      if (!std::isfinite(c[0]) || !std::isfinite(c[1]) || !std::isfinite(c[2])) {
        throw InputError("normal map '" + path + "' holds NaN or infinity at pixel (" +
                         std::to_string(x) + ", " + std::to_string(y) + "); give finite normals");
      }
      bool background = raw.channels() == 4 && raw.at(y, x, 3) < 0.5f;
      Eigen::Vector3f n(c[0], c[1], c[2]);
      if (encoded) {
        background = background || (c[0] == 1.0f && c[1] == 1.0f && c[2] == 1.0f) ||
                     (c[0] == 0.0f && c[1] == 0.0f && c[2] == 0.0f);
        n = 2.0f * n - Eigen::Vector3f::Ones();  // n = 2c − 1
      }
      n.y() *= flip_y;
      // Mid-grey in 8 bits is 127/255 or 128/255, |2c − 1| ≈ 0.004 per channel: 0.05 catches it
      // while every real unit normal, quantized, stays near length 1.
      const float len = n.norm();
      if (len < 0.05f) {
        background = true;
        n.setZero();
      } else {
        n /= len;
      }
      for (int k = 0; k < 3; ++k) d.normals.at(y, x, k) = n[k];
      d.mask.at(y, x) = background ? 0.0f : 1.0f;
    }
  }
  return d;
}

Camera read_camera(const std::string& path, int view, const Image& like) {
  const std::vector<NamedCamera> cameras = read_cameras(path);
  if (view < 0 || static_cast<std::size_t>(view) >= cameras.size()) {
    throw InputError("--view " + std::to_string(view) + " is not in '" + path + "', which has " +
                     std::to_string(cameras.size()) + " camera(s): 0 … " +
                     std::to_string(cameras.size() - 1));
  }
  const Camera camera = cameras[static_cast<std::size_t>(view)].camera;
  if (camera.width != like.width() || camera.height != like.height()) {
    throw InputError("--camera '" + path + "', camera " + std::to_string(view) + " is " +
                     std::to_string(camera.width) + "×" + std::to_string(camera.height) +
                     " but the normal map is " + size_text(like) +
                     "; give the view the normal map was rendered from");
  }
  return camera;
}

// The camera whose world frame is the view frame (for --pixel-size): yaw 180 puts the camera on
// +Z looking along −Z, so its view axes are the world axes and world = view + (0, 0, distance).
Camera view_frame_camera(int width, int height, double pixel_size) {
  Camera c;
  c.yaw_deg = 180.0;
  c.width = width;
  c.height = height;
  c.half_extent = 0.5 * pixel_size * std::min(width, height);
  return c;
}

void check_output_folder(const std::string& path, const char* flag) {
  const fs::path parent = fs::absolute(fs::path(path)).parent_path();
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) {
    throw InputError(std::string(flag) + " '" + path + "': the folder '" + parent.string() +
                     "' does not exist; create it first");
  }
}

void check_finite_at_least(double v, double low, bool strict, const char* flag) {
  if (!std::isfinite(v) || v < low || (strict && v == low)) {
    throw InputError(std::string(flag) + " must be finite and " + (strict ? ">" : "≥") + " " +
                     std::to_string(low) + " (got " + std::to_string(v) + ")");
  }
}

void run_integrate(const IntegrateArgs& args) {
  if (args.quiet) spdlog::set_level(spdlog::level::err);
  // Argument checks first, before reading anything large.
  if (lower_extension(args.output) != ".exr") {
    throw InputError("-o '" + args.output +
                     "': the depth map is written as OpenEXR; name it *.exr");
  }
  const std::string mesh_ext = lower_extension(args.mesh);
  if (!args.mesh.empty() && mesh_ext != ".ply" && mesh_ext != ".glb" && mesh_ext != ".obj") {
    throw InputError("--mesh '" + args.mesh + "': use a .ply, .glb or .obj name");
  }
  if (args.convention != "e3d" && args.convention != "bini" && args.convention != "directx") {
    throw InputError("--convention '" + args.convention + "': use e3d, bini or directx");
  }
  if (args.camera.empty() != !args.view.has_value()) {
    throw InputError("--camera and --view go together: --camera cameras.json --view N");
  }
  check_finite_at_least(args.lambda1, 0.0, false, "--lambda1");
  check_finite_at_least(args.lambda2, 0.0, false, "--lambda2");
  check_finite_at_least(args.k, 0.0, true, "--k");
  if (args.pixel_size) check_finite_at_least(*args.pixel_size, 0.0, true, "--pixel-size");
  if (args.max_iterations < 1) throw InputError("--max-iterations must be ≥ 1");
  if (!args.kept.empty() && args.prior.empty()) {
    throw InputError("--kept needs --prior: λ2 pulls the kept pixels toward the prior depth");
  }
  std::vector<std::string> inputs = {args.normals};
  for (const std::string* p : {&args.mask, &args.prior, &args.kept, &args.camera}) {
    if (!p->empty()) inputs.push_back(*p);
  }
  std::vector<std::string> outputs = {args.output};
  if (!args.mesh.empty()) outputs.push_back(args.mesh);
  if (!args.weights.empty()) {
    for (const char* name : {"w_u.png", "w_v.png", "filter_mask.png"}) {
      outputs.push_back((fs::path(args.weights) / name).string());
    }
  }
  for (const std::string& in : inputs) {
    for (const std::string& out : outputs) refuse_overwriting_input(in, out);
  }
  check_output_folder(args.output, "-o");
  if (!args.mesh.empty()) check_output_folder(args.mesh, "--mesh");
  std::error_code ec;
  if (!args.weights.empty() && fs::exists(args.weights, ec) &&
      !fs::is_directory(args.weights, ec)) {
    throw InputError("--weights '" + args.weights + "' is a file; give a folder");
  }

  const DecodedNormals decoded = decode_normals(args.normals, args.convention);
  const int h = decoded.normals.height(), w = decoded.normals.width();
  BiniInput input;
  input.normals = decoded.normals;
  input.mask =
      args.mask.empty() ? decoded.mask : read_layer(args.mask, "--mask", decoded.normals, true);
  std::size_t foreground = 0;
  for (const float v : input.mask.data()) foreground += v > 0.5f ? 1 : 0;
  if (foreground == 0) {
    throw InputError(args.mask.empty()
                         ? "normal map '" + args.normals +
                               "' is background everywhere (white, black or zero normals); "
                               "nothing to integrate"
                         : "--mask '" + args.mask + "' selects no pixel (none is > 0.5)");
  }
  // Where the mask admits a pixel the map says is background, that normal is zero and BiNI
  // would refuse it with a less specific message.
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (input.mask.at(y, x) > 0.5f && decoded.normals.at(y, x, 2) == 0.0f &&
          decoded.normals.at(y, x, 0) == 0.0f && decoded.normals.at(y, x, 1) == 0.0f) {
        throw InputError("--mask '" + args.mask + "' includes pixel (" + std::to_string(x) + ", " +
                         std::to_string(y) + "), where the normal map '" + args.normals +
                         "' has no normal (zero length); fix the mask or the map");
      }
    }
  }
  if (!args.prior.empty()) {
    input.prior_depth = read_layer(args.prior, "--prior", input.normals, false);
  }
  if (!args.kept.empty()) input.kept_mask = read_layer(args.kept, "--kept", input.normals, true);

  std::optional<Camera> camera;
  double pixel_size = args.pixel_size.value_or(1.0);
  if (!args.camera.empty()) {
    if (args.pixel_size) {
      throw InputError("give either --camera/--view or --pixel-size, not both");
    }
    camera = read_camera(args.camera, *args.view, input.normals);
    pixel_size = e3d::pixel_size(*camera);
  }

  BiniOptions options;
  options.k = args.k;
  options.lambda1 = args.lambda1;
  options.lambda2 = args.lambda2;
  options.pixel_size = pixel_size;
  options.max_outer_iterations = args.max_iterations;
  options.progress = [](int iteration, double energy, int cg) {
    spdlog::info("iteration {:3d}  energy {:.6g}  CG iterations {}", iteration, energy, cg);
  };
  spdlog::info("integrate {}: {}×{}, {} foreground pixels, pixel size {:g}{}{}", args.normals, w, h,
               foreground, pixel_size, args.prior.empty() ? "" : ", prior " + args.prior,
               args.kept.empty() ? "" : ", kept " + args.kept);
  BiniResult result;
  try {
    result = integrate_bini(input, options);
  } catch (const SolverError& e) {
    throw SolverError(std::string(e.what()) +
                      "; raise --max-iterations, or give a --prior to anchor the depth");
  }

  // Everything is computed before the first file is written, so that a refusal (no surface for
  // --mesh) leaves no output behind; each file is then written atomically.
  Mesh mesh;
  if (!args.mesh.empty()) {
    if (camera) {
      mesh = patch_mesh(result.depth, input.normals, input.mask, *camera);
    } else {
      const Camera c = view_frame_camera(w, h, pixel_size);
      mesh = patch_mesh(result.depth, input.normals, input.mask, c);
      const Eigen::Vector3f offset = camera_position(c).cast<float>();
      for (Eigen::Vector3f& p : mesh.positions) p -= offset;
    }
    if (mesh.faces.empty()) {
      throw InputError("--mesh: the foreground has no 2×2 block of pixels, so no surface");
    }
    mesh.materials = {Material{}};
  }
  const Image filter_mask =
      args.weights.empty() ? Image() : reliability_mask(result.w_u, result.w_v, input.mask);

  write_image(args.output, result.depth, BitDepth::kFloat);
  if (!args.weights.empty()) {
    const fs::path dir(args.weights);
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) throw IoError("--weights '" + args.weights + "': cannot create it: " + ec.message());
    write_image(dir / "w_u.png", result.w_u, BitDepth::k16);
    write_image(dir / "w_v.png", result.w_v, BitDepth::k16);
    write_image(dir / "filter_mask.png", filter_mask);
  }
  if (!args.mesh.empty()) {
    write_mesh(args.mesh, mesh);
    spdlog::info("wrote {} ({} vertices, {} faces)", args.mesh, mesh.positions.size(),
                 mesh.faces.size());
  }
  spdlog::info("wrote {}: {} outer iterations, {} CG iterations, {}", args.output,
               result.outer_iterations, result.cg_iterations,
               result.converged ? "converged" : "not converged");
}

}  // namespace

Command add_integrate(CLI::App& app) {
  auto args = std::make_shared<IntegrateArgs>();
  app.add_option("normals", args->normals,
                 "Normal map: PNG (n = 2c - 1, 8 or 16 bit) or EXR (n itself), view space")
      ->required();
  app.add_option("-o,--output", args->output, "Depth map to write (.exr; +inf on background)")
      ->required();
  app.add_option("--mask", args->mask,
                 "Foreground mask PNG (> 0.5); default: pixels not white/black/zero/transparent");
  app.add_option("--prior", args->prior, "Prior depth EXR (eq. 1's d), in the output's units");
  app.add_option("--lambda1", args->lambda1, "Prior weight on every foreground pixel")
      ->capture_default_str();
  app.add_option("--lambda2", args->lambda2, "Extra prior weight on the --kept pixels")
      ->capture_default_str();
  app.add_option("--kept", args->kept, "Mask PNG (> 0.5) of the pixels that get lambda2");
  app.add_option("--k", args->k, "Sigmoid sharpness of the bilateral weights")
      ->capture_default_str();
  app.add_option("--mesh", args->mesh, "Also write the integrated surface (.ply, .glb or .obj)");
  app.add_option("--weights", args->weights,
                 "Folder for w_u.png, w_v.png (16 bit) and filter_mask.png (created if missing)");
  CLI::Option* camera = app.add_option("--camera", args->camera,
                                       "cameras.json of `elevate3d render` or of a refine run "
                                       "directory, a run's views.json, or the run directory");
  CLI::Option* view = app.add_option("--view", args->view, "Index of the camera in --camera");
  CLI::Option* size = app.add_option("--pixel-size", args->pixel_size,
                                     "Units per pixel when there is no camera (default 1)");
  size->excludes(camera);
  camera->needs(view);
  view->needs(camera);
  app.add_option("--convention", args->convention,
                 "Normal map axes: e3d (x right, y up, z to viewer), bini (alias of e3d), "
                 "directx (y down)")
      ->capture_default_str();
  app.add_option("--max-iterations", args->max_iterations,
                 "Outer iterations before giving up (exit 1)")
      ->capture_default_str();
  app.add_flag("--quiet", args->quiet, "No progress output");
  return [args] { run_integrate(*args); };
}

}  // namespace e3d::cli
