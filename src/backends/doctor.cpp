#include "backends/doctor.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "serving/client.hpp"
#include "models/remote/contract.hpp"
#include "render/depth_control.hpp"
#include "render/gbuffer.hpp"

namespace e3d {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string tensors_text(const std::vector<oip::TensorMetadata>& list) {
  std::string s;
  for (const oip::TensorMetadata& t : list) {
    s += (s.empty() ? "" : ", ") + t.name + " " + std::string(oip::datatype_name(t.datatype)) +
         " " + oip::shape_text(t.shape) + (t.optional ? " (optional)" : "");
  }
  return s;
}

std::string shape_text(int h, int w, int c) {
  return std::to_string(w) + "×" + std::to_string(h) + "×" + std::to_string(c);
}

// Runs `body` as one check: its detail on success, the error message on failure.
DoctorCheck run_check(const std::string& name, const std::function<std::string()>& body) {
  DoctorCheck c;
  c.name = name;
  const auto t0 = Clock::now();
  try {
    c.detail = body();
    c.passed = true;
  } catch (const std::exception& e) {
    c.detail = e.what();
  }
  c.seconds = seconds_since(t0);
  return c;
}

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = static_cast<double>(a.size());
  double ma = 0.0, mb = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ma += a[i];
    mb += b[i];
  }
  ma /= n;
  mb /= n;
  double sab = 0.0, saa = 0.0, sbb = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return saa > 0.0 && sbb > 0.0 ? sab / std::sqrt(saa * sbb) : 0.0;
}

AxisVerdict verdict(double r, double shape) {
  if (shape < kMinShapeRatio || std::abs(r) < kMinCorrelation) return AxisVerdict::inconclusive;
  return r < 0.0 ? AxisVerdict::flipped : AxisVerdict::ok;
}

}  // namespace

const char* to_string(AxisVerdict v) {
  switch (v) {
    case AxisVerdict::ok:
      return "ok";
    case AxisVerdict::flipped:
      return "flipped";
    case AxisVerdict::inconclusive:
      return "inconclusive";
  }
  return "?";
}

NormalsComparison compare_normals(const Image& predicted, const Image& rendered,
                                  const Image& foreground) {
  if (predicted.channels() != 3 || rendered.channels() != 3 || foreground.channels() != 1 ||
      predicted.height() != rendered.height() || predicted.width() != rendered.width() ||
      foreground.height() != rendered.height() || foreground.width() != rendered.width()) {
    throw InputError("compare_normals: two H×W×3 normal maps and an H×W×1 foreground expected");
  }
  std::vector<double> px, py, rx, ry;
  double angle = 0.0, pred_xy = 0.0, rend_xy = 0.0;
  for (int y = 0; y < rendered.height(); ++y) {
    for (int x = 0; x < rendered.width(); ++x) {
      if (foreground.at(y, x) <= 0.5f) continue;
      const float* p = predicted.pixel(y, x);
      const float* r = rendered.pixel(y, x);
      const double pl = std::sqrt(double(p[0]) * p[0] + double(p[1]) * p[1] + double(p[2]) * p[2]);
      const double rl = std::sqrt(double(r[0]) * r[0] + double(r[1]) * r[1] + double(r[2]) * r[2]);
      if (!(pl > 1e-9) || !(rl > 1e-9) || !std::isfinite(pl)) continue;
      const double dot = (p[0] * r[0] + p[1] * r[1] + p[2] * r[2]) / (pl * rl);
      angle += std::acos(std::clamp(dot, -1.0, 1.0));
      px.push_back(p[0] / pl);
      py.push_back(p[1] / pl);
      rx.push_back(r[0] / rl);
      ry.push_back(r[1] / rl);
      pred_xy += std::hypot(px.back(), py.back());
      rend_xy += std::hypot(rx.back(), ry.back());
    }
  }
  if (px.empty()) throw InputError("compare_normals: no foreground pixel with two normals");
  NormalsComparison c;
  c.pixels = static_cast<std::int64_t>(px.size());
  c.mean_angle_deg = angle / static_cast<double>(px.size()) * 180.0 / std::numbers::pi;
  c.correlation_x = pearson(px, rx);
  c.correlation_y = pearson(py, ry);
  c.shape_ratio = rend_xy > 0.0 ? pred_xy / rend_xy : 0.0;
  c.x = verdict(c.correlation_x, c.shape_ratio);
  c.y = verdict(c.correlation_y, c.shape_ratio);
  return c;
}

DoctorReport run_doctor(const DoctorOptions& o) {
  if (o.resolution < 32 || o.resolution % 16 != 0) {
    throw InputError("doctor: --resolution must be a multiple of 16, at least 32");
  }
  DoctorReport report;
  const OipClient client(o.remote.client);
  const RemoteModelNames& n = o.remote.names;

  // ---- Every model's metadata against the contract.
  bool velocity_text = false;
  auto model_check = [&](const std::string& name, ModelRole role) {
    report.checks.push_back(run_check("model " + name, [&] {
      const oip::ModelMetadata m = client.metadata(name);
      check_metadata(m, role, client.where(name));
      std::string s = "platform '" + m.platform + "'; in: " + tensors_text(m.inputs) +
                      "; out: " + tensors_text(m.outputs);
      if (m.downsampling_factor)
        s += "; downsampling factor " + std::to_string(*m.downsampling_factor);
      if (role == ModelRole::velocity) {
        for (const oip::TensorMetadata& t : m.inputs) {
          velocity_text = velocity_text || t.name == contract::kEncoderHiddenStates ||
                          t.name == contract::kPooledProjections;
        }
      }
      return s;
    }));
  };
  model_check(n.vae_encode, ModelRole::vae_encode);
  model_check(n.vae_decode, ModelRole::vae_decode);
  model_check(n.velocity, ModelRole::velocity);
  if (velocity_text) model_check(n.text_encode, ModelRole::text_encode);
  if (!n.normals.empty()) model_check(n.normals, ModelRole::normals);
  const bool models_ok = std::all_of(report.checks.begin(), report.checks.end(),
                                     [](const DoctorCheck& c) { return c.passed; });
  if (!models_ok) {
    DoctorCheck skipped;
    skipped.name = "calls";
    skipped.detail = "not run: fix the models above first";
    report.checks.push_back(skipped);
    report.passed = false;
    return report;
  }

  // ---- One call of each kind on a frontally lit sphere.
  std::unique_ptr<RemoteModels> models;
  report.checks.push_back(run_check("connect", [&] {
    models = std::make_unique<RemoteModels>(o.remote);
    return std::string(models->takes_depth_control() ? "velocity takes depth control (K = 8C)"
                                                     : "velocity takes no depth control") +
           (velocity_text ? models->uses_prompt_id()
                                ? "; prompt by id (the worker keeps the embeddings)"
                                : "; prompt embeddings sent with every call"
                          : "");
  }));
  if (!models) {
    report.passed = false;
    return report;
  }
  const Mesh sphere = make_icosphere(5, 0.5f);
  const Camera cam = fit_camera(sphere, 0.0, 0.0, o.resolution, o.resolution);
  const GBuffer g = render_gbuffer(sphere, cam);
  Image image(o.resolution, o.resolution, 3, 1.0f);
  for (int y = 0; y < o.resolution; ++y) {
    for (int x = 0; x < o.resolution; ++x) {
      if (g.foreground.at(y, x) <= 0.5f) continue;
      // Grey albedo lit from the camera: brightness follows n_z.
      const float shade = 0.8f * (0.2f + 0.8f * std::max(0.0f, g.normal.at(y, x, 2)));
      for (int c = 0; c < 3; ++c) image.at(y, x, c) = shade;
    }
  }
  const std::string size = std::to_string(o.resolution) + "×" + std::to_string(o.resolution);

  Latent z;
  report.checks.push_back(run_check("call encode", [&] {
    z = models->codec().encode(image);
    return size + " image → " + shape_text(z.height(), z.width(), z.channels()) + " latent";
  }));
  Latent x_t, v;
  if (!z.empty()) {
    std::mt19937 rng(7);
    std::normal_distribution<float> normal;
    x_t = z;
    for (float& value : x_t.data()) value = 0.5f * value + 0.5f * normal(rng);
    // The image is also the self-exemplar source of a served built-in velocity (`serve`).
    RemoteExemplars exemplars;
    exemplars.self_exemplar_source = image;
    const std::unique_ptr<VelocityModel> velocity = models->velocity(exemplars);
    Conditioning cond;
    cond.prompt = o.prompt;
    cond.depth = disparity_control(g.depth);
    for (const char* which : {"call velocity (first)", "call velocity (again: caches warm)"}) {
      report.checks.push_back(run_check(which, [&] {
        v = velocity->velocity(x_t, 0.5, cond);
        const RemoteCallStats st = models->stats();
        return std::string("σ 0.5") +
               (models->takes_depth_control() ? ", with the sphere's depth control" : "") +
               ", velocity " + shape_text(v.height(), v.width(), v.channels()) +
               " finite; request " + std::to_string(st.request_bytes_last) + " bytes; " +
               std::to_string(st.text_calls) + " text call(s) so far";
      }));
    }
  }
  if (!v.empty()) {
    report.checks.push_back(run_check("call decode", [&] {
      Latent x0 = x_t;
      for (std::size_t i = 0; i < x0.data().size(); ++i) x0.data()[i] -= 0.5f * v.data()[i];
      const Image back = models->codec().decode(x0);
      return shape_text(x0.height(), x0.width(), x0.channels()) + " latent → " +
             shape_text(back.height(), back.width(), back.channels()) + " image";
    }));
  }
  if (models->normals() != nullptr) {
    std::optional<NormalsComparison> compared;
    DoctorCheck c = run_check("call normals", [&] {
      const Image pred = models->normals()->predict(image, g.foreground);
      compared = compare_normals(pred, g.normal, g.foreground);
      const NormalsComparison& cmp = *compared;
      std::ostringstream s;
      s.precision(3);
      s << "mean angle " << cmp.mean_angle_deg
        << "° to the sphere's rendered normals; x: r = " << cmp.correlation_x << " ("
        << to_string(cmp.x) << "), y: r = " << cmp.correlation_y << " (" << to_string(cmp.y)
        << "); shape ratio " << cmp.shape_ratio;
      if (cmp.x == AxisVerdict::flipped || cmp.y == AxisVerdict::flipped) {
        throw BackendError(
            s.str() + ": the predicted " +
            std::string(cmp.x == AxisVerdict::flipped
                            ? (cmp.y == AxisVerdict::flipped ? "x and y axes look" : "x axis looks")
                            : "y axis looks") +
            " flipped against elevate3d's view space (x right, y up, z toward the "
            "camera); fix the worker's conversion (contract.marigold_to_view_space)");
      }
      if (cmp.x == AxisVerdict::inconclusive || cmp.y == AxisVerdict::inconclusive) {
        s << "; inconclusive: the prediction carries little shape on a smooth sphere, so the axes "
             "could not be checked";
      }
      return s.str();
    });
    c.warning =
        c.passed && compared &&
        (compared->x == AxisVerdict::inconclusive || compared->y == AxisVerdict::inconclusive);
    report.checks.push_back(c);
  }
  report.passed = std::all_of(report.checks.begin(), report.checks.end(),
                              [](const DoctorCheck& c) { return c.passed; });
  return report;
}

}  // namespace e3d
