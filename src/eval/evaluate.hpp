#pragma once
// The evaluation protocol of `elevate3d eval` and `elevate3d benchmark` (issue 7; paper section
// 5.2, Tables 1 and 3): models (typically the degraded "LQ" input and its "refined" output) are
// compared with the high-quality ("HQ") model they came from, on texture (rendered images) and on
// geometry (surface samples and rendered normal maps).
//
// Frame. Every model is evaluated in the HQ's normalized frame: normalization_of(hq) (centre of
// the HQ bounding box at the origin, largest HQ extent 1) is applied to the HQ *and to every
// model*. `degrade` and `refine` write their outputs in their input's frame, so this one
// similarity aligns them; no registration is attempted. A model that does not overlap the HQ
// after this alignment (a different object, or one written in another frame) is refused with an
// InputError: bounding-box IoU below kMinBoxIou, or a symmetric mean Chamfer distance
// (GeometryMetrics::chamfer_l1) above kMaxChamferFraction of the HQ bounding-box diagonal.
// All distances below are in these normalized units.
//
// Views. `views` cameras from evaluation_views(), each fitted to the HQ (fit_camera(hq, yaw, pitch,
// R, R)) and used unchanged for every model, so the images are pixel-aligned.
//
// Texture metrics, per view, on colour renders with 2×2 supersampling composited over white
// (RGB = a·rgb + (1 − a)·1): the evaluation mask is the HQ render's foreground (pixel centres);
//   psnr       PSNR (image_metrics.hpp, peak 1) against the HQ render over the mask, capped at
//              EvalOptions::psnr_cap (identical renders give +inf before the cap)
//   texture_mse  the mean squared error that PSNR reports, 10^(−psnr/10) (peak 1): the texture
//              metric whose gap closed is reported (HQ's own is 0)
//   ssim       SSIM (image_metrics.hpp, RGB channels averaged) against the HQ render over the mask
//   brisque    BRISQUE of the model's whole render (no reference; lower is better)
//   rapsd_gap  rapsd_high_band_gap(model render, HQ render), whole images (0 = same spectrum)
// Geometry metrics:
//   normal_angle_deg  per view, the mean over the pixels that are foreground in both the model's
//              and the HQ's render of the angle between n_model and n_hq in degrees, n the
//              rendered view-space unit normals (interpolated vertex normals, the side seen);
//              a view where no pixel is foreground in both gets NaN and is left out of the mean
//   chamfer_l2, chamfer_l1, normal_consistency, fscore (and precision, recall): from
//              `surface_samples` area-weighted samples of each surface, see geometry_metrics.hpp.
// The reported texture metrics and normal_angle_deg are the means over the views of the per-view
// values (as the paper averages per rendered image); the per-view values are kept too.
// Gap closed (eval/gap_closed.hpp): when one of the models is named "LQ", every other model's
// gap_closed (LQ → HQ) on texture_mse, chamfer_l2 and normal_angle_deg is reported too.

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "eval/geometry_metrics.hpp"
#include "eval/image_metrics.hpp"
#include "views/presets.hpp"

namespace e3d {

// Refusal thresholds of the overlap check (see above).
inline constexpr double kMinBoxIou = 0.1;
inline constexpr double kMaxChamferFraction = 0.1;

struct EvalOptions {
  int views = 16;                 // evaluation views, 1..1024
  int resolution = 512;           // square renders, 16..4096 px (16: BRISQUE's minimum)
  int surface_samples = 200000;   // per surface, 100..2·10⁷
  double fscore_fraction = 0.01;  // F-score τ / HQ bbox diagonal, in (0, 1)
  std::uint64_t seed = 0;         // surface sampling; the same for every model
  double psnr_cap = 100.0;        // dB, > 0; reported for identical renders (PSNR = +inf)
  std::filesystem::path brisque_model_dir = kBrisqueModelDir;
  // The views of the contact sheet: this many of the evaluation views, evenly spread over them.
  int sheet_views = 4;
};

// A model to evaluate, in the HQ's original frame (as `degrade` and `refine` write it).
struct EvalModel {
  std::string name;  // row label, e.g. "LQ", "refined"; unique and non-empty
  Mesh mesh;
  double seconds = std::numeric_limits<double>::quiet_NaN();  // time to make it (NaN: unknown)
};

// The per-view values of one model (see the definitions above).
struct ViewMetrics {
  double psnr = 0.0;
  double texture_mse = 0.0;
  double ssim = 0.0;
  double brisque = 0.0;
  double rapsd_gap = 0.0;
  double normal_angle_deg = 0.0;
};

struct ModelMetrics {
  std::string name;
  // Texture: means over the views.
  double psnr = 0.0;
  double texture_mse = 0.0;
  double ssim = 0.0;
  double brisque = 0.0;
  double rapsd_gap = 0.0;
  // Geometry.
  double chamfer_l2 = 0.0;
  double chamfer_l1 = 0.0;
  double normal_consistency = 0.0;
  double fscore = 0.0;
  double precision = 0.0;
  double recall = 0.0;
  double normal_angle_deg = 0.0;  // mean over the views
  double box_iou = 0.0;           // of the aligned bounding boxes (the overlap check)
  double seconds = std::numeric_limits<double>::quiet_NaN();  // EvalModel::seconds
  // Gap closed LQ → HQ (NaN for LQ itself, for every model when no model is named "LQ", and
  // where LQ equals HQ): texture_mse, chamfer_l2, normal_angle_deg.
  double closed_texture_mse = std::numeric_limits<double>::quiet_NaN();
  double closed_chamfer_l2 = std::numeric_limits<double>::quiet_NaN();
  double closed_normal_angle = std::numeric_limits<double>::quiet_NaN();
  std::vector<ViewMetrics> per_view;
  std::vector<double> rapsd_power;  // RAPSD of the renders, averaged over the views (per bin)
};

struct EvalReport {
  EvalOptions options;
  std::vector<ViewAngles> views;
  double fscore_threshold = 0.0;  // absolute, normalized units
  double hq_diagonal = 0.0;       // of the normalized HQ's bounding box
  double hq_brisque = 0.0;        // mean over the views of the HQ renders' BRISQUE
  std::vector<double> hq_brisque_per_view;
  std::vector<double> rapsd_frequency;  // cycles per pixel, the bins of rapsd_power
  std::vector<double> hq_rapsd_power;   // HQ RAPSD averaged over the views
  std::vector<ModelMetrics> models;     // in the order given
  double seconds = 0.0;                 // wall time of evaluate_models
};

// `n` view directions spread evenly on the sphere (a Fibonacci lattice: pitch = asin(1 −
// (2i + 1)/n), yaw advancing by the golden angle from an offset), none within 1° of a view of
// main_schedule(), so the evaluation never looks from where the refinement looked.
// Throws InputError for n < 1 or n > 1024.
std::vector<ViewAngles> evaluation_views(int n);

// Evaluates every model against `hq` (see the definitions above). Models and HQ are given in the
// HQ's frame. Throws InputError for invalid options, an HQ or a model without faces, duplicate or
// empty names, no models, and a model that does not overlap the HQ (naming it, with its IoU and
// Chamfer distance); IoError when the BRISQUE model files are missing.
EvalReport evaluate_models(const Mesh& hq, const std::vector<EvalModel>& models,
                           const EvalOptions& options = {});

// Writes into `dir` (created if missing; each file written atomically):
//   metrics.json  to_json(report)
//   metrics.md    the table of format_table(report)
//   contact_sheet.png  for options.sheet_views views, one row per view: each model then the HQ,
//                 textured; then each model and the HQ as flat-shaded normals ((n + 1)/2 of the
//                 face normals, the side seen)
//   rapsd.png     the view-averaged RAPSD of each model and of the HQ, log-log, labelled axes
// `models` and `hq` are those given to evaluate_models (the sheet renders them again).
// Throws IoError when `dir` cannot be created or written.
void write_eval_report(const EvalReport& report, const Mesh& hq,
                       const std::vector<EvalModel>& models, const std::filesystem::path& dir);

// Markdown table in the layout of the paper's Table 1: one row per model (then an "HQ" row with
// its BRISQUE), columns PSNR ↑, SSIM ↑, BRISQUE ↓, RAPSD gap ↓, Chamfer-L2 ↓, NC ↑, F-score ↑,
// normal angle ↓, time; followed by the protocol's parameters.
std::string format_table(const EvalReport& report);

// Every field above; NaN and infinity are written as null.
nlohmann::json to_json(const EvalReport& report);

}  // namespace e3d
