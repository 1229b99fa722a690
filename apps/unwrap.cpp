// `elevate3d unwrap MODEL -o OUT.glb [--faces N] [--texture-size 4096]`: decimate (optional),
// build our UV atlas and bake the input's look onto it (texture/unwrap.hpp).
#include <cctype>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "apps/commands.hpp"
#include "apps/progress.hpp"
#include "core/error.hpp"
#include "io/mesh_io.hpp"
#include "texture/unwrap.hpp"

namespace e3d::cli {
namespace {

struct UnwrapArgs {
  std::string input;
  std::string output;
  UnwrapOptions options;
  bool quiet = false;
  ReadOptions read;
};

// The steps' shares of the run time, for the ETA: on the 1M-face bench torus with a 4096² texture
// (bench/RESULTS.md, "unwrap") read 3%, index 3%, atlas 27%, bake 57%, write 10%; decimation,
// only when asked for, is given the atlas's share.
std::vector<std::pair<std::string, double>> step_weights(bool decimate) {
  std::vector<std::pair<std::string, double>> w{{"read", 0.03}, {"index", 0.03}};
  if (decimate) w.emplace_back("decimate", 0.27);
  w.insert(w.end(), {{"atlas", 0.27}, {"bake", 0.57}, {"write", 0.10}});
  return w;
}

// k of N steps, the step running and an ETA: elapsed time over the weight of the steps done.
class UnwrapProgress {
 public:
  UnwrapProgress(bool quiet, bool decimate)
      : quiet_(quiet), bar_(stderr_is_terminal()), weights_(step_weights(decimate)) {}

  void step(const std::string& name) {
    const auto now = Clock::now();
    if (!current_.empty()) finish(now);
    current_ = name;
    step_t0_ = now;
    if (quiet_) return;
    std::size_t k = 0;
    while (k < weights_.size() && weights_[k].first != name) ++k;
    double total = 0.0;
    for (const auto& [n, w] : weights_) total += w;
    bar_.update(done_weight_ / total, fmt::format("step {}/{} {}", k + 1, weights_.size(), name));
  }

  void done() {
    if (!current_.empty()) finish(Clock::now());
    current_.clear();
    bar_.done();
  }

 private:
  void finish(Clock::time_point now) {
    const double s = seconds_between(step_t0_, now);
    for (const auto& [n, w] : weights_) {
      if (n == current_) done_weight_ += w;
    }
    if (!quiet_) bar_.line(fmt::format("unwrap: {} {:.2f} s", current_, s));
  }

  bool quiet_;
  ProgressBar bar_;
  std::vector<std::pair<std::string, double>> weights_;
  std::string current_;
  Clock::time_point step_t0_;
  double done_weight_ = 0.0;
};

void run_unwrap(const UnwrapArgs& args) {
  refuse_overwriting_input(args.input, args.output);
  std::string ext = std::filesystem::path(args.output).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".glb" && ext != ".obj") {
    throw InputError("unwrap: output '" + args.output + "': write .glb or .obj (got '" + ext +
                     "')");
  }
  UnwrapProgress progress(args.quiet, args.options.faces > 0);
  UnwrapOptions options = args.options;
  options.step_started = [&](const std::string& s) { progress.step(s); };
  UnwrapStats stats;
  try {
    progress.step("read");
    const Mesh mesh = read_mesh(args.input, nullptr, args.read);
    const Mesh out = unwrap_mesh(mesh, options, &stats);
    progress.step("write");
    write_mesh(args.output, out);
  } catch (...) {
    progress.done();
    throw;
  }
  progress.done();
  const ExportStats& e = stats.export_stats;
  spdlog::info(
      "unwrapped {}: {} -> {} faces, {} charts ({:.1f}% packed, L2 stretch {:.4f}), {}² texture "
      "({} texels covered); wrote {}",
      args.input, stats.faces_in, e.faces, e.atlas.charts, 100.0 * e.atlas.packing_efficiency,
      e.atlas.l2_stretch, args.options.texture_size, e.bake.covered_texels, args.output);
}

}  // namespace

Command add_unwrap(CLI::App& app) {
  auto args = std::make_shared<UnwrapArgs>();
  UnwrapOptions& o = args->options;
  app.add_option("input", args->input, "Textured model (.glb .gltf .obj .ply)")->required();
  app.add_option("-o,--output", args->output, "Output model (.glb or .obj)")->required();
  app.add_option("--faces", o.faces, "Decimate to at most N faces first (0: keep every face)")
      ->capture_default_str();
  app.add_option("--texture-size", o.texture_size, "Side of the baked square texture")
      ->capture_default_str();
  app.add_option("--gutter", o.gutter, "Texels between charts")->capture_default_str();
  app.add_flag("--quiet", args->quiet, "No progress output");
  add_read_options(app, args->read);
  return [args] { run_unwrap(*args); };
}

}  // namespace e3d::cli
