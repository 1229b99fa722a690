#include "eval/evaluate.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <exception>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>

#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include "core/atomic_write.hpp"
#include "core/camera.hpp"
#include "core/contact_sheet.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/image_ops.hpp"
#include "core/transform.hpp"
#include "eval/gap_closed.hpp"
#include "eval/plot.hpp"
#include "render/gbuffer.hpp"

namespace e3d {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Unit vector from the origin toward the camera of a view (core/camera.hpp's placement).
Eigen::Vector3d view_vector(const ViewAngles& v) {
  const double yaw = v.yaw_deg * kDeg;
  const double pitch = v.pitch_deg * kDeg;
  return {-std::sin(yaw) * std::cos(pitch), std::sin(pitch), -std::cos(yaw) * std::cos(pitch)};
}

double angle_between_deg(const ViewAngles& a, const ViewAngles& b) {
  return std::acos(std::clamp(view_vector(a).dot(view_vector(b)), -1.0, 1.0)) / kDeg;
}

// Fibonacci lattice on the sphere: n points of equal area share, pitch from the latitude bands'
// centres, yaw advancing by the golden angle 360°·(2 − φ) ≈ 137.508°.
std::vector<ViewAngles> fibonacci_views(int n, double yaw_offset_deg) {
  const double golden = 360.0 * (2.0 - std::numbers::phi);
  std::vector<ViewAngles> views;
  views.reserve(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    ViewAngles v;
    v.pitch_deg = std::asin(std::clamp(z, -1.0, 1.0)) / kDeg;
    v.yaw_deg = std::fmod(yaw_offset_deg + golden * i, 360.0);
    views.push_back(v);
  }
  return views;
}

void check_options(const EvalOptions& o) {
  if (o.views < 1 || o.views > 1024) {
    throw InputError("eval: the number of views must be in 1..1024 (got " +
                     std::to_string(o.views) + ")");
  }
  if (o.resolution < 16 || o.resolution > 4096) {
    throw InputError("eval: the resolution must be in 16..4096 pixels (got " +
                     std::to_string(o.resolution) + "); BRISQUE and SSIM need at least 16");
  }
  if (o.surface_samples < 100 || o.surface_samples > 20000000) {
    throw InputError("eval: the surface sample count must be in 100..20,000,000 (got " +
                     std::to_string(o.surface_samples) + ")");
  }
  if (!(o.fscore_fraction > 0.0) || !(o.fscore_fraction < 1.0)) {
    throw InputError("eval: the F-score threshold fraction must be in (0, 1) (got " +
                     std::to_string(o.fscore_fraction) + ")");
  }
  if (!(o.psnr_cap > 0.0) || !std::isfinite(o.psnr_cap)) {
    throw InputError("eval: the PSNR cap must be positive and finite");
  }
  if (o.sheet_views < 1) throw InputError("eval: the contact sheet needs at least one view");
}

// The models and the HQ in the HQ's normalized frame (see the header).
struct Aligned {
  Similarity transform;
  Mesh hq;
  std::vector<Mesh> models;
};

Aligned align(const Mesh& hq, const std::vector<EvalModel>& models) {
  if (hq.faces.empty()) throw InputError("eval: the HQ model has no faces");
  Aligned a;
  a.transform = normalization_of(hq);
  a.hq = hq;
  apply_similarity(a.hq, a.transform);
  for (const EvalModel& m : models) {
    if (m.mesh.faces.empty()) throw InputError("eval: model '" + m.name + "' has no faces");
    Mesh copy = m.mesh;
    apply_similarity(copy, a.transform);
    a.models.push_back(std::move(copy));
  }
  return a;
}

std::vector<Camera> cameras_for(const Mesh& hq_aligned, const std::vector<ViewAngles>& views,
                                int resolution) {
  std::vector<Camera> cams;
  cams.reserve(views.size());
  for (const ViewAngles& v : views) {
    cams.push_back(fit_camera(hq_aligned, v.yaw_deg, v.pitch_deg, resolution, resolution));
  }
  return cams;
}

double mean_of(const std::vector<double>& values) {
  double sum = 0.0;
  std::size_t n = 0;
  for (double v : values) {
    if (std::isnan(v)) continue;
    sum += v;
    ++n;
  }
  return n == 0 ? std::numeric_limits<double>::quiet_NaN() : sum / static_cast<double>(n);
}

// Everything one view contributes.
struct ViewResult {
  double hq_brisque = 0.0;
  std::vector<double> hq_power;
  std::vector<double> frequency;
  std::vector<ViewMetrics> models;
  std::vector<std::vector<double>> model_power;
};

ViewResult evaluate_view(const Camera& camera, const MeshRenderer& hq,
                         const std::vector<MeshRenderer>& renderers, const EvalOptions& options) {
  RenderOptions ro;
  ro.supersample = true;
  const GBuffer hq_gb = hq.render(camera, ro);
  const Image hq_rgb = over_white(hq_gb.color);
  ViewResult r;
  r.hq_brisque = brisque(hq_rgb, options.brisque_model_dir);
  Rapsd hq_spectrum = rapsd(hq_rgb);
  r.hq_power = std::move(hq_spectrum.power);
  r.frequency = std::move(hq_spectrum.frequency);
  for (const MeshRenderer& renderer : renderers) {
    const GBuffer gb = renderer.render(camera, ro);
    const Image rgb = over_white(gb.color);
    ViewMetrics m;
    m.psnr = std::min(psnr(rgb, hq_rgb, &hq_gb.foreground), options.psnr_cap);
    m.texture_mse = std::pow(10.0, -m.psnr / 10.0);
    m.ssim = ssim(rgb, hq_rgb, &hq_gb.foreground);
    m.brisque = brisque(rgb, options.brisque_model_dir);
    m.rapsd_gap = rapsd_high_band_gap(rgb, hq_rgb);
    m.normal_angle_deg = normal_angle_deg(gb.normal, gb.foreground, hq_gb.normal, hq_gb.foreground);
    r.models.push_back(m);
    r.model_power.push_back(rapsd(rgb).power);
  }
  return r;
}

// Per-bin mean of equally long spectra.
std::vector<double> mean_spectrum(const std::vector<const std::vector<double>*>& spectra) {
  std::vector<double> out(spectra.front()->size(), 0.0);
  for (const auto* s : spectra) {
    for (std::size_t k = 0; k < out.size(); ++k) out[k] += (*s)[k];
  }
  for (double& v : out) v /= static_cast<double>(spectra.size());
  return out;
}

}  // namespace

std::vector<ViewAngles> evaluation_views(int n) {
  if (n < 1 || n > 1024) {
    throw InputError("evaluation views: the count must be in 1..1024 (got " + std::to_string(n) +
                     ")");
  }
  const std::vector<ViewAngles> main = main_schedule();
  // Start off the main schedule's yaws (multiples of 90°) and turn the lattice until no view is
  // within 1° of a main view: the refinement saw those views, so evaluating there would flatter it.
  for (int attempt = 0; attempt < 360; ++attempt) {
    const std::vector<ViewAngles> views = fibonacci_views(n, 20.0 + 1.3 * attempt);
    bool clear = true;
    for (const ViewAngles& v : views) {
      for (const ViewAngles& m : main) {
        if (angle_between_deg(v, m) < 1.0) clear = false;
      }
    }
    if (clear) return views;
  }
  // 12 one-degree caps cover far less than the sphere, so some turn always clears them.
  throw SolverError("evaluation views: no rotation of the lattice avoids the main schedule");
}

EvalReport evaluate_models(const Mesh& hq, const std::vector<EvalModel>& models,
                           const EvalOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  check_options(options);
  if (models.empty()) throw InputError("eval: no model to evaluate");
  std::set<std::string> names;
  for (const EvalModel& m : models) {
    if (m.name.empty()) throw InputError("eval: every model needs a name");
    if (!names.insert(m.name).second) {
      throw InputError("eval: two models are named '" + m.name + "'");
    }
  }
  // BRISQUE runs last, on every view: a missing model file is reported before the minutes of work.
  for (const char* file : {"brisque_model_live.yml", "brisque_range_live.yml"}) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(options.brisque_model_dir / file, ec)) {
      throw IoError("eval: the BRISQUE model file " + (options.brisque_model_dir / file).string() +
                    " is missing (install Debian's opencv-data)");
    }
  }
  const Aligned aligned = align(hq, models);

  EvalReport report;
  report.options = options;
  report.views = evaluation_views(options.views);
  const Bounds hq_box = bounding_box(aligned.hq);
  report.hq_diagonal = hq_box.diagonal();
  report.fscore_threshold = options.fscore_fraction * report.hq_diagonal;

  // Renderers first: they validate the meshes' index arrays, which the sampler relies on.
  const MeshRenderer hq_renderer(aligned.hq);
  std::vector<MeshRenderer> renderers;
  renderers.reserve(models.size());
  for (const Mesh& m : aligned.models) renderers.emplace_back(m);

  // Geometry and the overlap check, before any rendering work.
  SurfaceSamples hq_samples;
  try {
    hq_samples = sample_surface(aligned.hq, options.surface_samples, options.seed);
  } catch (const InputError& e) {
    throw InputError(std::string("eval: the HQ model: ") + e.what());
  }
  // Boxes grown by 1% of the diagonal, so that flat (zero-volume) models still have an overlap.
  const float margin = 0.01f * static_cast<float>(report.hq_diagonal);
  for (std::size_t i = 0; i < models.size(); ++i) {
    ModelMetrics mm;
    mm.name = models[i].name;
    mm.seconds = models[i].seconds;
    mm.box_iou = box_iou(inflate(hq_box, margin), inflate(bounding_box(aligned.models[i]), margin));
    if (mm.box_iou < kMinBoxIou) {
      throw InputError(fmt::format(
          "eval: model '{}' does not overlap the HQ model in the HQ's frame (bounding-box IoU "
          "{:.3f} < {}); models must be in the HQ's coordinates, as degrade and refine write them",
          mm.name, mm.box_iou, kMinBoxIou));
    }
    SurfaceSamples samples;
    try {
      samples = sample_surface(aligned.models[i], options.surface_samples, options.seed);
    } catch (const InputError& e) {
      throw InputError("eval: model '" + mm.name + "': " + e.what());
    }
    const GeometryMetrics g = compare_samples(samples, hq_samples, report.fscore_threshold);
    if (g.chamfer_l1 > kMaxChamferFraction * report.hq_diagonal) {
      throw InputError(fmt::format(
          "eval: model '{}' does not overlap the HQ model in the HQ's frame (mean Chamfer "
          "distance {:.4f} > {} of the HQ diagonal {:.4f}); is it a model of the same object, "
          "in the HQ's coordinates?",
          mm.name, g.chamfer_l1, kMaxChamferFraction, report.hq_diagonal));
    }
    mm.chamfer_l2 = g.chamfer_l2;
    mm.chamfer_l1 = g.chamfer_l1;
    mm.normal_consistency = g.normal_consistency;
    mm.precision = g.precision;
    mm.recall = g.recall;
    mm.fscore = g.fscore;
    report.models.push_back(std::move(mm));
  }

  const double geometry_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  spdlog::debug("eval: geometry metrics of {} model(s) in {:.2f} s", models.size(),
                geometry_seconds);

  // Views in parallel (each render then runs on its thread alone, since nested OpenMP regions are
  // inactive): the image metrics are single-threaded, so this keeps every core busy.
  const std::vector<Camera> cameras = cameras_for(aligned.hq, report.views, options.resolution);
  std::vector<ViewResult> results(cameras.size());
  std::exception_ptr failure;
  const auto n_views = static_cast<std::int64_t>(cameras.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (std::int64_t v = 0; v < n_views; ++v) {
    try {
      results[static_cast<std::size_t>(v)] =
          evaluate_view(cameras[static_cast<std::size_t>(v)], hq_renderer, renderers, options);
    } catch (...) {
      // An exception may not leave an OpenMP region: the first is kept and rethrown after it.
#pragma omp critical(e3d_eval_failure)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);

  report.rapsd_frequency = results.front().frequency;
  std::vector<const std::vector<double>*> hq_spectra;
  for (const ViewResult& r : results) {
    report.hq_brisque_per_view.push_back(r.hq_brisque);
    hq_spectra.push_back(&r.hq_power);
  }
  report.hq_brisque = mean_of(report.hq_brisque_per_view);
  report.hq_rapsd_power = mean_spectrum(hq_spectra);
  for (std::size_t i = 0; i < report.models.size(); ++i) {
    ModelMetrics& mm = report.models[i];
    std::vector<double> psnr_v, mse_v, ssim_v, brisque_v, gap_v, angle_v;
    std::vector<const std::vector<double>*> spectra;
    for (const ViewResult& r : results) {
      const ViewMetrics& m = r.models[i];
      mm.per_view.push_back(m);
      psnr_v.push_back(m.psnr);
      mse_v.push_back(m.texture_mse);
      ssim_v.push_back(m.ssim);
      brisque_v.push_back(m.brisque);
      gap_v.push_back(m.rapsd_gap);
      angle_v.push_back(m.normal_angle_deg);
      spectra.push_back(&r.model_power[i]);
    }
    mm.psnr = mean_of(psnr_v);
    mm.texture_mse = mean_of(mse_v);
    mm.ssim = mean_of(ssim_v);
    mm.brisque = mean_of(brisque_v);
    mm.rapsd_gap = mean_of(gap_v);
    mm.normal_angle_deg = mean_of(angle_v);
    mm.rapsd_power = mean_spectrum(spectra);
  }
  const auto lq = std::find_if(report.models.begin(), report.models.end(),
                               [](const ModelMetrics& m) { return m.name == "LQ"; });
  if (lq != report.models.end()) {
    for (ModelMetrics& m : report.models) {
      if (&m == &*lq) continue;
      m.closed_texture_mse = gap_closed(lq->texture_mse, m.texture_mse, 0.0);
      m.closed_chamfer_l2 = gap_closed(lq->chamfer_l2, m.chamfer_l2, 0.0);
      m.closed_normal_angle = gap_closed(lq->normal_angle_deg, m.normal_angle_deg, 0.0);
    }
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  spdlog::debug("eval: {} views in {:.2f} s", report.views.size(),
                report.seconds - geometry_seconds);
  return report;
}

// ---- Report files ----------------------------------------------------------------------------

namespace {

// NaN and infinities have no JSON form: null.
nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

nlohmann::json numbers(const std::vector<double>& values) {
  nlohmann::json a = nlohmann::json::array();
  for (double v : values) a.push_back(number(v));
  return a;
}

std::string cell(double v, const char* format) {
  return std::isfinite(v) ? fmt::format(fmt::runtime(format), v) : std::string("—");
}

std::string seconds_cell(double s) {
  if (!std::isfinite(s)) return "—";
  if (s < 120.0) return fmt::format("{:.1f} s", s);
  if (s < 7200.0) return fmt::format("{:.1f} min", s / 60.0);
  return fmt::format("{:.1f} h", s / 3600.0);
}

// View-space face normals of the side seen, as (n + 1)/2 colours (white background): the facets
// themselves, which show the geometry's resolution where interpolated normals would hide it.
Image flat_normals(const Mesh& mesh, const GBuffer& gb) {
  const Camera& cam = gb.camera;
  const Eigen::Matrix3d rot = view_rotation(cam);
  const Eigen::Vector3d dir = view_direction(cam);
  Image out(cam.height, cam.width, 3, 1.0f);
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      const std::int32_t f = gb.face_at(y, x);
      if (f < 0) continue;
      Eigen::Vector3d n = face_normal(mesh, static_cast<std::size_t>(f)).cast<double>();
      if (n.dot(dir) > 0.0) n = -n;  // back-facing: show the side seen, as the renderer does
      const Eigen::Vector3d v = rot * n;
      for (int c = 0; c < 3; ++c) out.at(y, x, c) = static_cast<float>(0.5 * (v[c] + 1.0));
    }
  }
  return out;
}

std::array<float, 3> series_color(std::size_t i) {
  static constexpr std::array<std::array<float, 3>, 6> kPalette{{{0.85f, 0.2f, 0.15f},
                                                                 {0.1f, 0.4f, 0.85f},
                                                                 {0.2f, 0.65f, 0.2f},
                                                                 {0.75f, 0.45f, 0.0f},
                                                                 {0.55f, 0.25f, 0.7f},
                                                                 {0.0f, 0.6f, 0.65f}}};
  return kPalette[i % kPalette.size()];
}

void write_text(const std::filesystem::path& path, const std::string& text) {
  write_atomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    out.close();
    if (!out) throw IoError("cannot write " + tmp.string());
  });
}

}  // namespace

nlohmann::json to_json(const EvalReport& report) {
  const EvalOptions& o = report.options;
  nlohmann::json j;
  j["protocol"] = {
      {"views", o.views},
      {"resolution", o.resolution},
      {"supersampling", "2x2"},
      {"surface_samples", o.surface_samples},
      {"seed", o.seed},
      {"fscore_fraction", o.fscore_fraction},
      {"fscore_threshold", number(report.fscore_threshold)},
      {"psnr_cap", o.psnr_cap},
      {"frame", "HQ normalized: bounding-box centre at the origin, largest extent 1"},
      {"hq_diagonal", number(report.hq_diagonal)},
      {"chamfer_l2", "0.5 * (mean squared nearest-sample distance model->HQ + HQ->model)"},
  };
  nlohmann::json views = nlohmann::json::array();
  for (const ViewAngles& v : report.views) {
    views.push_back({{"yaw", v.yaw_deg}, {"pitch", v.pitch_deg}});
  }
  j["views"] = views;
  j["hq"] = {{"brisque", number(report.hq_brisque)},
             {"brisque_per_view", numbers(report.hq_brisque_per_view)},
             {"rapsd_power", numbers(report.hq_rapsd_power)}};
  j["rapsd_frequency"] = numbers(report.rapsd_frequency);
  nlohmann::json models = nlohmann::json::array();
  for (const ModelMetrics& m : report.models) {
    nlohmann::json per_view = nlohmann::json::array();
    for (const ViewMetrics& v : m.per_view) {
      per_view.push_back({{"psnr", number(v.psnr)},
                          {"texture_mse", number(v.texture_mse)},
                          {"ssim", number(v.ssim)},
                          {"brisque", number(v.brisque)},
                          {"rapsd_gap", number(v.rapsd_gap)},
                          {"normal_angle_deg", number(v.normal_angle_deg)}});
    }
    models.push_back({{"name", m.name},
                      {"psnr", number(m.psnr)},
                      {"texture_mse", number(m.texture_mse)},
                      {"ssim", number(m.ssim)},
                      {"brisque", number(m.brisque)},
                      {"rapsd_gap", number(m.rapsd_gap)},
                      {"chamfer_l2", number(m.chamfer_l2)},
                      {"chamfer_l1", number(m.chamfer_l1)},
                      {"normal_consistency", number(m.normal_consistency)},
                      {"fscore", number(m.fscore)},
                      {"precision", number(m.precision)},
                      {"recall", number(m.recall)},
                      {"normal_angle_deg", number(m.normal_angle_deg)},
                      {"box_iou", number(m.box_iou)},
                      {"seconds", number(m.seconds)},
                      {"gap_closed",
                       {{"texture_mse", number(m.closed_texture_mse)},
                        {"chamfer_l2", number(m.closed_chamfer_l2)},
                        {"normal_angle_deg", number(m.closed_normal_angle)}}},
                      {"per_view", per_view},
                      {"rapsd_power", numbers(m.rapsd_power)}});
  }
  j["models"] = models;
  j["seconds"] = number(report.seconds);
  return j;
}

std::string format_table(const EvalReport& report) {
  std::ostringstream s;
  s << "| Model | PSNR ↑ | SSIM ↑ | BRISQUE ↓ | RAPSD gap ↓ | Chamfer-L2 ↓ | NC ↑ | F-score ↑ "
       "| Normal angle ↓ | Time ↓ |\n";
  s << "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const ModelMetrics& m : report.models) {
    s << "| " << m.name << " | " << cell(m.psnr, "{:.2f}") << " | " << cell(m.ssim, "{:.4f}")
      << " | " << cell(m.brisque, "{:.2f}") << " | " << cell(m.rapsd_gap, "{:.3f}") << " | "
      << cell(m.chamfer_l2, "{:.3e}") << " | " << cell(m.normal_consistency, "{:.4f}") << " | "
      << cell(m.fscore, "{:.4f}") << " | " << cell(m.normal_angle_deg, "{:.2f}°") << " | "
      << seconds_cell(m.seconds) << " |\n";
  }
  s << "| HQ (reference) | — | — | " << cell(report.hq_brisque, "{:.2f}")
    << " | — | — | — | — | — | — |\n\n";
  const bool any_gap = std::any_of(report.models.begin(), report.models.end(), [](const auto& m) {
    return m.name != "LQ" &&
           (std::isfinite(m.closed_texture_mse) || std::isfinite(m.closed_chamfer_l2) ||
            std::isfinite(m.closed_normal_angle));
  });
  if (any_gap) {
    s << "Gap closed, LQ → HQ ((LQ − model) / (LQ − HQ): 1 reached HQ, 0 no better than LQ, "
         "negative worse):\n\n"
         "| Model | texture MSE | Chamfer-L2 | normal angle |\n|---|---:|---:|---:|\n";
    for (const ModelMetrics& m : report.models) {
      if (m.name == "LQ") continue;
      s << "| " << m.name << " | " << cell(m.closed_texture_mse, "{:.3f}") << " | "
        << cell(m.closed_chamfer_l2, "{:.3f}") << " | " << cell(m.closed_normal_angle, "{:.3f}")
        << " |\n";
    }
    s << "\n";
  }
  const EvalOptions& o = report.options;
  s << fmt::format(
      "{} views (Fibonacci lattice, none of the main schedule) at {}² with 2×2 supersampling; "
      "PSNR/SSIM over the HQ foreground (PSNR capped at {} dB); {} surface samples per model "
      "(seed {}); Chamfer-L2 = mean squared nearest-sample distance, both directions averaged, "
      "in HQ-normalized units (largest extent 1); F-score at τ = {:.4g} ({}% of the HQ diagonal); "
      "evaluation took {:.1f} s.\n",
      o.views, o.resolution, o.psnr_cap, o.surface_samples, o.seed, report.fscore_threshold,
      100.0 * o.fscore_fraction, report.seconds);
  return s.str();
}

void write_eval_report(const EvalReport& report, const Mesh& hq,
                       const std::vector<EvalModel>& models, const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    throw IoError("eval: cannot create the report folder '" + dir.string() +
                  "': " + (ec ? ec.message() : std::string("not a directory")));
  }
  write_text(dir / "metrics.json", to_json(report).dump(2) + "\n");
  write_text(dir / "metrics.md", "# Evaluation\n\n" + format_table(report));

  // Contact sheet: the sheet views evenly picked from the evaluation views.
  const Aligned aligned = align(hq, models);
  const int n_views = static_cast<int>(report.views.size());
  const int n_sheet = std::min(report.options.sheet_views, n_views);
  std::vector<const Mesh*> meshes;
  std::vector<std::string> labels;
  for (std::size_t i = 0; i < models.size(); ++i) {
    meshes.push_back(&aligned.models[i]);
    labels.push_back(models[i].name);
  }
  meshes.push_back(&aligned.hq);
  labels.push_back("HQ");
  std::vector<MeshRenderer> renderers;
  for (const Mesh* m : meshes) renderers.emplace_back(*m);
  std::vector<ContactSheetTile> tiles;
  RenderOptions ro;
  ro.supersample = true;
  for (int k = 0; k < n_sheet; ++k) {
    const ViewAngles& v = report.views[static_cast<std::size_t>(k * n_views / n_sheet)];
    const Camera cam = fit_camera(aligned.hq, v.yaw_deg, v.pitch_deg, report.options.resolution,
                                  report.options.resolution);
    std::vector<ContactSheetTile> normal_tiles;
    for (std::size_t i = 0; i < meshes.size(); ++i) {
      const GBuffer gb = renderers[i].render(cam, ro);
      const std::string where = fmt::format(" yaw {:.0f} pitch {:.0f}", v.yaw_deg, v.pitch_deg);
      tiles.push_back({over_white(gb.color), labels[i] + where});
      normal_tiles.push_back({flat_normals(*meshes[i], gb), labels[i] + " normals"});
    }
    for (ContactSheetTile& t : normal_tiles) tiles.push_back(std::move(t));
  }
  const Image sheet = make_contact_sheet(tiles, static_cast<int>(2 * meshes.size()),
                                         std::min(256, report.options.resolution));
  write_image(dir / "contact_sheet.png", sheet);

  // RAPSD plot.
  std::vector<PlotSeries> series;
  for (std::size_t i = 0; i < report.models.size(); ++i) {
    series.push_back({report.models[i].name, report.rapsd_frequency, report.models[i].rapsd_power,
                      series_color(i)});
  }
  series.push_back({"HQ", report.rapsd_frequency, report.hq_rapsd_power, {0.0f, 0.0f, 0.0f}});
  LogLogPlot plot;
  plot.title = fmt::format("RAPSD of the renders (mean over {} views, {}px)", n_views,
                           report.options.resolution);
  plot.x_label = "spatial frequency (cycles per pixel)";
  plot.y_label = "power (luma^2)";
  write_image(dir / "rapsd.png", plot_loglog(series, plot));
}

}  // namespace e3d
