// bench_enhance2d: the paper's 2D enhancement protocol (section 5.3, issue 3) with the built-in
// backend. For each photograph: centre crop, degrade by ×8 area downsample + bicubic upsample, then
// refine with SDEdit / NC-SDEdit / HFS-SDEdit and an HFS σ × t_stop sweep; score every output
// against the sharp crop (PSNR, SSIM, low-pass PSNR, RAPSD high-band gap) and by BRISQUE, and
// print a markdown table of the means over images and seeds.
//
// Usage: bench_enhance2d FOLDER [--size 512] [--count N] [--seeds 0[,1,...]]
//                               [--images astronaut,chelsea,...] [--no-sweep] [--save DIR]
//                               [--aggregation average|tent|centre] [--stride S]
//                               (patch prior options; default builtin_patch_defaults())
// FOLDER: photographs (PNG/JPEG), e.g. the output of bench/fetch-skimage-photos. Files are taken
// in name order (only the stems listed by --images, when given); images smaller than the crop in
// either dimension are skipped.
//
// Settings (everything not named is builtin_sampler_defaults(): N = 30, no time shift, filter
// σ = 4 latent pixels at reference height 128, scaled with the latent height, blend until 25
// (no mask here, so no blending)):
//   SDEdit 0.4 / 0.8   strength 0.4 (start i = 18, 12 steps) / 0.8 (start i = 6, 24 steps)
//   NC-SDEdit, HFS     the builtin defaults: strength 0.5 (start i = 15, 15 steps), swap after the
//                      first 12 executed steps (swap_until = 3)
//   sweep              HFS, strength 0.5, σ ∈ {2, 4, 16} × paper t_stop ∈ {16, 18, 20, 22}.
// The paper's t_stop is counted on its own schedule (strength 0.95, start i = 1, swap iff
// i < N − t_stop), which gives 29 − t_stop swaps: 13, 11, 9, 7. The built-in backend starts at
// i = 15, where the literal t_stop ≥ 15 would give no swap at all (plain SDEdit 0.5, also listed).
// The sweep therefore keeps the paper's swap *count*: swap_until = N − (start + swaps), i.e. the
// first 13 / 11 / 9 / 7 of the 15 executed steps. The table lists both the paper's t_stop and
// the swaps each row really gets.

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "backends/registry.hpp"
#include "core/error.hpp"
#include "core/image.hpp"
#include "core/image_io.hpp"
#include "diffusion/sampler.hpp"
#include "diffusion/schedule.hpp"
#include "eval/image_metrics.hpp"

namespace {

namespace fs = std::filesystem;
using e3d::Image;
using e3d::SamplerOptions;
using e3d::SamplingMethod;

constexpr int kDegradeFactor = 8;
constexpr int kPaperSteps = 30;
constexpr double kPaperStrength = 0.95;

struct Args {
  fs::path folder;
  int size = 512;
  int count = std::numeric_limits<int>::max();
  std::vector<std::uint64_t> seeds = {0};
  std::vector<std::string> images;
  bool sweep = true;
  fs::path save;
  e3d::PatchPriorOptions patch = e3d::builtin_patch_defaults();
};

[[noreturn]] void usage(const std::string& why) {
  std::fprintf(stderr,
               "bench_enhance2d: %s\n"
               "usage: bench_enhance2d FOLDER [--size 512] [--count N] [--seeds 0,1,...]\n"
               "                       [--images stem1,stem2,...] [--no-sweep] [--save DIR]\n"
               "                       [--aggregation average|tent|centre] [--stride S]\n",
               why.c_str());
  std::exit(2);
}

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

long long parse_int(const std::string& s, const char* what) {
  try {
    std::size_t used = 0;
    const long long v = std::stoll(s, &used);
    if (used != s.size()) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    usage(std::string(what) + " must be an integer (got '" + s + "')");
  }
}

Args parse_args(int argc, char** argv) {
  Args a;
  bool have_folder = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage(arg + " needs a value");
      return argv[++i];
    };
    if (arg == "--size") {
      const long long v = parse_int(value(), "--size");
      if (v < 64 || v > 8192 || v % kDegradeFactor != 0) {
        usage("--size must be a multiple of 8 in [64, 8192]");
      }
      a.size = static_cast<int>(v);
    } else if (arg == "--count") {
      const long long v = parse_int(value(), "--count");
      if (v < 1) usage("--count must be >= 1");
      a.count = static_cast<int>(std::min<long long>(v, std::numeric_limits<int>::max()));
    } else if (arg == "--seeds") {
      a.seeds.clear();
      for (const std::string& s : split_commas(value())) {
        const long long v = parse_int(s, "--seeds");
        if (v < 0) usage("--seeds must be >= 0");
        a.seeds.push_back(static_cast<std::uint64_t>(v));
      }
      if (a.seeds.empty()) usage("--seeds needs at least one seed");
    } else if (arg == "--images") {
      a.images = split_commas(value());
    } else if (arg == "--no-sweep") {
      a.sweep = false;
    } else if (arg == "--save") {
      a.save = value();
    } else if (arg == "--aggregation") {
      const std::string v = value();
      if (v != "average" && v != "tent" && v != "centre") {
        usage("--aggregation must be average, tent or centre");
      }
      a.patch.aggregation = v == "centre" ? e3d::PatchAggregation::centre
                            : v == "tent" ? e3d::PatchAggregation::tent
                                          : e3d::PatchAggregation::average;
    } else if (arg == "--stride") {
      const long long v = parse_int(value(), "--stride");
      if (v < 1 || v > 7) usage("--stride must be in [1, 7]");
      a.patch.stride = static_cast<int>(v);
    } else if (arg == "-h" || arg == "--help") {
      usage("help");
    } else if (!arg.empty() && arg[0] == '-') {
      usage("unknown option " + arg);
    } else if (!have_folder) {
      a.folder = arg;
      have_folder = true;
    } else {
      usage("more than one folder given");
    }
  }
  if (!have_folder) usage("no photo folder given");
  return a;
}

bool is_photo(const fs::path& p) {
  std::string ext = p.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg";
}

Image centre_crop(const Image& img, int size) {
  const int y0 = (img.height() - size) / 2;
  const int x0 = (img.width() - size) / 2;
  Image out(size, size, img.channels());
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      for (int c = 0; c < img.channels(); ++c) out.at(y, x, c) = img.at(y0 + y, x0 + x, c);
    }
  }
  return out;
}

Image clamp01(Image img) {
  for (float& v : img.data()) v = std::clamp(v, 0.0f, 1.0f);
  return img;
}

// ×8 area downsample, then bicubic upsample back to the crop size (clamped to [0, 1]).
Image degrade(const Image& sharp) {
  const cv::Mat hq = e3d::to_mat(sharp);
  cv::Mat small;
  cv::Mat up;
  cv::resize(hq, small, cv::Size(sharp.width() / kDegradeFactor, sharp.height() / kDegradeFactor),
             0.0, 0.0, cv::INTER_AREA);
  cv::resize(small, up, cv::Size(sharp.width(), sharp.height()), 0.0, 0.0, cv::INTER_CUBIC);
  return clamp01(e3d::from_mat(up));
}

struct Row {
  std::string name;
  std::optional<SamplerOptions> options;  // none: no refinement (LQ) or the sharp crop (HQ)
  bool sharp = false;                     // the HQ reference row
  std::optional<int> paper_t_stop;
  // Sums over images × seeds.
  double psnr = 0, ssim = 0, lp_psnr = 0, brisque = 0, gap = 0, seconds = 0;
  int n = 0;
};

int swap_count(const SamplerOptions& o) {
  if (o.method == SamplingMethod::sdedit) return 0;
  const int start = e3d::start_index(o.steps, o.strength);
  const int last = std::min(o.steps, o.steps - o.swap_until);  // swap after step i iff i < last
  return std::max(0, last - start);
}

std::string fmt(double v, int decimals) {
  if (!std::isfinite(v)) return "—";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string file_stem_safe(const std::string& s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '.') ? c : '_';
  return out;
}

std::vector<Row> make_rows(bool sweep) {
  const SamplerOptions base = e3d::builtin_sampler_defaults();
  std::vector<Row> rows;
  Row hq;
  hq.name = "HQ (sharp crop)";
  hq.sharp = true;
  rows.push_back(hq);
  Row lq;
  lq.name = "LQ (×8 down + bicubic up)";
  rows.push_back(lq);
  auto add = [&](std::string name, SamplingMethod m, double strength, std::optional<int> swap_until,
                 std::optional<double> sigma, std::optional<int> paper_t_stop) {
    SamplerOptions o = base;
    o.method = m;
    o.strength = strength;
    if (swap_until) o.swap_until = *swap_until;
    if (sigma) o.filter_sigma = *sigma;
    Row r;
    r.name = std::move(name);
    r.options = o;
    r.paper_t_stop = paper_t_stop;
    rows.push_back(std::move(r));
  };
  add("SDEdit 0.4", SamplingMethod::sdedit, 0.4, {}, {}, {});
  add("SDEdit 0.5 (= HFS, literal t_stop ≥ 15)", SamplingMethod::sdedit, 0.5, {}, {}, {});
  add("SDEdit 0.8", SamplingMethod::sdedit, 0.8, {}, {}, {});
  add("NC-SDEdit (builtin defaults)", SamplingMethod::nc_sdedit, base.strength, {}, {}, {});
  add("HFS-SDEdit (builtin defaults)", SamplingMethod::hfs, base.strength, {}, {}, {});
  if (sweep) {
    const int paper_start = e3d::start_index(kPaperSteps, kPaperStrength);
    const int start = e3d::start_index(base.steps, base.strength);
    for (double sigma : {2.0, 4.0, 16.0}) {
      for (int t_stop : {16, 18, 20, 22}) {
        const int paper_swaps = std::max(0, (kPaperSteps - t_stop) - paper_start);
        const int swap_until = base.steps - (start + paper_swaps);
        add("HFS sweep", SamplingMethod::hfs, base.strength, swap_until, sigma, t_stop);
      }
    }
  }
  return rows;
}

void print_table(const std::vector<Row>& rows, int images, std::size_t seeds, int size) {
  std::printf(
      "\nbench_enhance2d: %d image(s) × %zu seed(s), %d² centre crops, ×8 area down + bicubic up; "
      "means over images × seeds; metrics against the sharp crop; s/img = sampler wall time\n\n",
      images, seeds, size);
  std::printf(
      "| row | method | strength | σ | paper t_stop | swaps / steps | PSNR | SSIM | LP-PSNR | "
      "BRISQUE ↓ | RAPSD gap ↓ | s/img |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    const double n = std::max(1, r.n);
    std::string method = "—", strength = "—", sigma = "—", tstop = "—", swaps = "—";
    if (r.options) {
      const SamplerOptions& o = *r.options;
      method = std::string(e3d::method_name(o.method));
      strength = fmt(o.strength, 2);
      if (o.method != SamplingMethod::sdedit) sigma = fmt(o.filter_sigma, 0);
      if (r.paper_t_stop) tstop = std::to_string(*r.paper_t_stop);
      const int executed = o.steps - e3d::start_index(o.steps, o.strength);
      swaps = std::to_string(swap_count(o)) + " / " + std::to_string(executed);
    }
    const double psnr = r.sharp ? std::numeric_limits<double>::infinity() : r.psnr / n;
    std::printf("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n", r.name.c_str(),
                method.c_str(), strength.c_str(), sigma.c_str(), tstop.c_str(), swaps.c_str(),
                fmt(psnr, 2).c_str(), fmt(r.ssim / n, 4).c_str(),
                fmt(r.sharp ? std::numeric_limits<double>::infinity() : r.lp_psnr / n, 2).c_str(),
                fmt(r.brisque / n, 1).c_str(), fmt(r.gap / n, 3).c_str(),
                r.options ? fmt(r.seconds / n, 2).c_str() : "—");
  }
  std::fflush(stdout);
}

int run(const Args& args) {
  if (!fs::is_directory(args.folder)) usage("'" + args.folder.string() + "' is not a folder");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(args.folder)) {
    if (!e.is_regular_file() || !is_photo(e.path())) continue;
    if (!args.images.empty() && std::find(args.images.begin(), args.images.end(),
                                          e.path().stem().string()) == args.images.end()) {
      continue;
    }
    files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (!args.save.empty()) fs::create_directories(args.save);

  std::vector<Row> rows = make_rows(args.sweep);
  int used = 0;
  for (const fs::path& file : files) {
    if (used >= args.count) break;
    const Image full = e3d::convert_channels(e3d::read_image(file), 3);
    if (full.height() < args.size || full.width() < args.size) {
      std::fprintf(stderr, "skip %s: %d×%d is smaller than the %d² crop\n",
                   file.filename().string().c_str(), full.width(), full.height(), args.size);
      continue;
    }
    ++used;
    const std::string stem = file.stem().string();
    const Image sharp = centre_crop(full, args.size);
    const Image lq = degrade(sharp);

    const auto t_backend = std::chrono::steady_clock::now();
    e3d::BackendConfig config;
    config.patch = args.patch;  // self-exemplars of lq, as `elevate3d enhance` does
    const std::unique_ptr<e3d::Backend> backend = e3d::make_backend("builtin", config);
    e3d::ViewContext view;
    view.image = lq;
    const std::unique_ptr<e3d::VelocityModel> velocity = backend->velocity_for(view);
    const double backend_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_backend).count();
    std::fprintf(stderr, "%s: %d² crop, builtin backend built in %.2f s\n", stem.c_str(), args.size,
                 backend_s);

    e3d::SamplerInput input;
    input.image = lq;
    for (Row& row : rows) {
      for (std::uint64_t seed : args.seeds) {
        Image out;
        double seconds = 0.0;
        if (row.sharp) {
          out = sharp;
        } else if (!row.options) {
          out = lq;
        } else {
          SamplerOptions o = *row.options;
          o.seed = seed;
          const auto t0 = std::chrono::steady_clock::now();
          const e3d::SampleResult res = e3d::sample(backend->codec(), *velocity, input, o);
          seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          out = clamp01(res.image);
        }
        const double p = row.sharp ? 0.0 : e3d::psnr(out, sharp);
        const double s = e3d::ssim(out, sharp);
        const double lp = row.sharp ? 0.0 : e3d::lowpass_psnr(out, sharp);
        const double b = e3d::brisque(out);
        const double g = e3d::rapsd_high_band_gap(out, sharp);
        row.psnr += p;
        row.ssim += s;
        row.lp_psnr += lp;
        row.brisque += b;
        row.gap += g;
        row.seconds += seconds;
        ++row.n;
        std::fprintf(stderr,
                     "  %-42s sigma %-4s t_stop %-3s seed %llu: PSNR %6.2f SSIM %.4f LP %6.2f "
                     "BRISQUE %5.1f gap %.3f  %.2f s\n",
                     row.name.c_str(),
                     row.options && row.options->method != SamplingMethod::sdedit
                         ? fmt(row.options->filter_sigma, 0).c_str()
                         : "-",
                     row.paper_t_stop ? std::to_string(*row.paper_t_stop).c_str() : "-",
                     static_cast<unsigned long long>(seed), p, s, lp, b, g, seconds);
        if (!args.save.empty() && !row.sharp) {
          std::string name = stem + "_" + row.name;
          if (row.paper_t_stop) {
            name +=
                "_s" + fmt(row.options->filter_sigma, 0) + "_t" + std::to_string(*row.paper_t_stop);
          }
          name += "_seed" + std::to_string(seed) + ".png";
          e3d::write_image(args.save / file_stem_safe(name), out);
        }
        if (!row.options) break;  // HQ and LQ do not depend on the seed
      }
    }
  }
  if (used == 0) usage("no usable photograph (PNG/JPEG at least the crop size) in the folder");
  print_table(rows, used, args.seeds.size(), args.size);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = parse_args(argc, argv);
  try {
    return run(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_enhance2d: %s\n", e.what());
    return 1;
  }
}
