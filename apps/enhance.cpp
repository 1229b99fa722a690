// `elevate3d enhance`: HFS-SDEdit (or SDEdit / NC-SDEdit) refinement of one 2D image with a model
// backend: the built-in weight-free patch-prior model (backends/), or models served over
// the Open Inference Protocol with --backend remote --endpoint URL (models/remote/).

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "apps/commands.hpp"
#include "backends/registry.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "diffusion/sampler.hpp"
#include "diffusion/schedule.hpp"

namespace e3d::cli {

namespace {

namespace fs = std::filesystem;

struct EnhanceArgs {
  std::string input;
  std::string output;
  std::string mask;
  std::string method = "hfs";
  std::optional<double> strength;
  std::optional<double> sigma;
  std::optional<int> swap_until;
  std::string exemplars;
  bool no_self_exemplars = false;
  std::uint64_t seed = 0;
  std::optional<int> steps;
  std::string save_steps;
  int downsample = 1;
  std::string backend = "builtin";
  std::string endpoint;
  double timeout = 600.0;
  int retries = 2;
  std::string token_env;
};

bool is_image_file(const fs::path& p) {
  std::string ext = p.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".exr" || ext == ".tif" ||
         ext == ".tiff" || ext == ".bmp" || ext == ".webp";
}

std::vector<Image> read_exemplar_folder(const std::string& dir) {
  if (!fs::is_directory(dir)) {
    throw InputError("--exemplars '" + dir + "' is not a folder; give a folder of images");
  }
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && is_image_file(e.path())) files.push_back(e.path());
  }
  if (files.empty()) {
    throw InputError("--exemplars '" + dir + "' holds no image (.png, .jpg, .exr, .tif, ...)");
  }
  std::sort(files.begin(), files.end());
  std::vector<Image> images;
  for (const fs::path& f : files) images.push_back(convert_channels(read_image(f), 3));
  return images;
}

void run_enhance(const EnhanceArgs& args) {
  refuse_overwriting_input(args.input, args.output);
  // Option checks first, before any expensive work.
  if (args.strength && !(*args.strength > 0.0 && *args.strength <= 1.0)) {
    throw InputError("--strength must be in (0, 1] (got " + std::to_string(*args.strength) + ")");
  }
  if (args.sigma && !(*args.sigma > 0.0)) {
    throw InputError("--sigma must be > 0 latent pixels (got " + std::to_string(*args.sigma) + ")");
  }
  if (args.steps && *args.steps < 1) {
    throw InputError("--steps must be ≥ 1 (got " + std::to_string(*args.steps) + ")");
  }
  if (args.downsample < 1) throw InputError("--downsample must be ≥ 1");
  const SamplingMethod method = parse_method(args.method);

  const Image image = convert_channels(read_image(args.input), 3);
  if (image.height() % args.downsample != 0 || image.width() % args.downsample != 0) {
    throw InputError("input '" + args.input + "' (" + std::to_string(image.width()) + "×" +
                     std::to_string(image.height()) + ") is not a multiple of --downsample " +
                     std::to_string(args.downsample));
  }
  SamplerInput input;
  input.image = image;
  if (!args.mask.empty()) {
    Image mask = convert_channels(read_image(args.mask), 1);
    if (mask.height() != image.height() || mask.width() != image.width()) {
      throw InputError("mask '" + args.mask + "' is " + std::to_string(mask.width()) + "×" +
                       std::to_string(mask.height()) + ", the input " +
                       std::to_string(image.width()) + "×" + std::to_string(image.height()) +
                       "; give a mask of the input's size");
    }
    input.mask = std::move(mask);
  }

  BackendConfig config;
  if (!args.exemplars.empty()) config.exemplars = read_exemplar_folder(args.exemplars);
  config.self_exemplars = !args.no_self_exemplars;
  config.working_downsample = args.downsample;
  config.remote.client.endpoint = args.endpoint;
  config.remote.client.call_timeout_s = args.timeout;
  config.remote.client.retries = args.retries;
  if (!args.token_env.empty()) {
    const char* t = std::getenv(args.token_env.c_str());
    if (t == nullptr || *t == '\0') {
      throw InputError("--token-env " + args.token_env + " names an unset environment variable");
    }
    config.remote.client.bearer_token = t;
  }
  if (args.backend != "remote" && !args.endpoint.empty()) {
    throw InputError("--endpoint is for --backend remote (got --backend " + args.backend + ")");
  }
  const std::unique_ptr<Backend> backend = make_backend(args.backend, config);
  ViewContext view;
  view.image = image;
  const std::unique_ptr<VelocityModel> velocity = backend->velocity_for(view);

  SamplerOptions options = backend->sampler_defaults();
  options.method = method;
  options.seed = args.seed;
  if (args.steps) options.steps = *args.steps;
  if (args.strength) options.strength = *args.strength;
  if (args.sigma) options.filter_sigma = *args.sigma;
  if (args.swap_until) {
    options.swap_until = *args.swap_until;
  } else {
    // The built-in share of swapped steps (the first 80% of the executed ones) for any --steps
    // and --strength.
    options.swap_until = swap_until_for_share(options.steps, options.strength);
  }

  if (!args.save_steps.empty()) fs::create_directories(args.save_steps);
  const int start = start_index(options.steps, options.strength);
  spdlog::info("enhance {}: {}x{}, {} with the {} backend{}, steps {} to {} of {}", args.input,
               image.width(), image.height(), method_name(options.method), args.backend,
               args.endpoint.empty() ? "" : " at " + args.endpoint, start + 1, options.steps,
               options.steps);
  const LatentCodec& codec = backend->codec();
  const std::string save_dir = args.save_steps;
  const SampleResult result = sample(codec, *velocity, input, options, [&](const StepInfo& s) {
    const bool swapped =
        options.method != SamplingMethod::sdedit && s.steps - s.step > options.swap_until;
    spdlog::info("step {}/{}  sigma {:.3f} -> {:.3f}{}", s.step + 1, s.steps, s.sigma, s.sigma_next,
                 swapped ? "  (swap)" : "");
    if (!save_dir.empty()) {
      char name[32];
      std::snprintf(name, sizeof name, "x0_step%02d.png", s.step);
      write_image(fs::path(save_dir) / name, codec.decode(s.x0_estimate));
    }
    return true;
  });
  write_image(args.output, result.image);
  spdlog::info("wrote {} ({} steps)", args.output, result.steps_run);
}

}  // namespace

Command add_enhance(CLI::App& app) {
  auto args = std::make_shared<EnhanceArgs>();
  app.add_option("input", args->input, "Image to refine (PNG, JPEG, EXR)")->required();
  app.add_option("-o,--output", args->output, "Output image (.png, .jpg, .exr)")->required();
  app.add_option("--mask", args->mask,
                 "Refinement mask of the input's size (white = refine, black = keep)");
  app.add_option("--method", args->method, "hfs | sdedit | nc-sdedit")->capture_default_str();
  app.add_option("--strength", args->strength, "img2img strength in (0, 1] (builtin default 0.5)");
  app.add_option("--sigma", args->sigma,
                 "Low-pass sigma in latent pixels at latent height 128 (default 4)");
  app.add_option("--swap-until", args->swap_until,
                 "t_stop: swap after step i while N - i > t_stop (default: the first 80% of the "
                 "executed steps)");
  app.add_option("--exemplars", args->exemplars,
                 "Folder of exemplar images whose patches form the prior (added to the input's "
                 "own downscales)");
  app.add_flag("--no-self-exemplars", args->no_self_exemplars,
               "Do not use the input's 1/2, 1/4, 1/8 downscales as exemplars");
  app.add_option("--seed", args->seed, "Random seed")->capture_default_str();
  app.add_option("--steps", args->steps, "Schedule steps N (default 30)");
  app.add_option("--downsample", args->downsample,
                 "Work at 1/k of the input resolution (input size must be a multiple)")
      ->capture_default_str();
  app.add_option("--save-steps", args->save_steps,
                 "Folder to write the model's x0 estimate of every step into");
  app.add_option("--backend", args->backend,
                 "Model backend: builtin (in process), remote (Open Inference Protocol server) "
                 "or identity (returns the input: a check of the sampler and codec)")
      ->capture_default_str();
  app.add_option("--endpoint", args->endpoint,
                 "Remote backend server, e.g. http://127.0.0.1:8000 (elevate3d serve, the GPU "
                 "worker, Triton)");
  app.add_option("--timeout", args->timeout, "Remote backend: seconds per model call")
      ->capture_default_str();
  app.add_option("--retries", args->retries,
                 "Remote backend: retries of a call that failed in transport or got 502/503/504")
      ->capture_default_str();
  app.add_option("--token-env", args->token_env,
                 "Remote backend: environment variable holding a bearer token");
  return [args] { run_enhance(*args); };
}

}  // namespace e3d::cli
