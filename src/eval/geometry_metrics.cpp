#include "eval/geometry_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <string>

#include <open3d/geometry/KDTreeFlann.h>

#include "core/error.hpp"

namespace e3d {

SurfaceSamples sample_surface(const Mesh& mesh, int count, std::uint64_t seed) {
  if (count < 1) {
    throw InputError("surface sampling: the sample count must be at least 1 (got " +
                     std::to_string(count) + ")");
  }
  // Cumulative face areas in double: 200k faces of very different sizes keep their share.
  std::vector<double> cumulative(mesh.faces.size());
  double total = 0.0;
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    total += face_area(mesh, f);
    cumulative[f] = total;
  }
  if (!(total > 0.0) || !std::isfinite(total)) {
    throw InputError("surface sampling: the mesh has no surface area (" +
                     std::to_string(mesh.faces.size()) + " faces, total area " +
                     std::to_string(total) + ")");
  }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  SurfaceSamples samples;
  samples.points.reserve(static_cast<std::size_t>(count));
  samples.normals.reserve(static_cast<std::size_t>(count));
  samples.faces.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    const double pick = uniform(rng) * total;
    auto it = std::upper_bound(cumulative.begin(), cumulative.end(), pick);
    if (it == cumulative.end()) --it;
    // Zero-area faces have the same cumulative value as their predecessor and are never chosen.
    const auto f = static_cast<std::size_t>(it - cumulative.begin());
    const double r1 = std::sqrt(uniform(rng));
    const double r2 = uniform(rng);
    const Eigen::Vector3i& face = mesh.faces[f];
    const Eigen::Vector3d p0 = mesh.positions[static_cast<std::size_t>(face[0])].cast<double>();
    const Eigen::Vector3d p1 = mesh.positions[static_cast<std::size_t>(face[1])].cast<double>();
    const Eigen::Vector3d p2 = mesh.positions[static_cast<std::size_t>(face[2])].cast<double>();
    // Uniform on the triangle: Osada et al., "Shape distributions" (2002), eq. (1).
    const Eigen::Vector3d p = (1.0 - r1) * p0 + r1 * (1.0 - r2) * p1 + r1 * r2 * p2;
    samples.points.push_back(p.cast<float>());
    samples.normals.push_back(face_normal(mesh, f));
    samples.faces.push_back(static_cast<std::uint32_t>(f));
  }
  return samples;
}

namespace {

void check_samples(const SurfaceSamples& s, const char* which) {
  if (s.points.empty()) {
    throw InputError(std::string("geometry metrics: the ") + which + " has no surface samples");
  }
  if (s.points.size() != s.normals.size()) {
    throw InputError(std::string("geometry metrics: the ") + which + " has " +
                     std::to_string(s.points.size()) + " sample points but " +
                     std::to_string(s.normals.size()) + " normals");
  }
}

// Per-direction sums of one "from → to" nearest-neighbour pass.
struct DirectedSums {
  double squared = 0.0;
  double distance = 0.0;
  double abs_cosine = 0.0;
  double within = 0.0;  // count of d < τ
};

DirectedSums directed(const SurfaceSamples& from, const SurfaceSamples& to, double threshold) {
  Eigen::MatrixXd data(3, static_cast<Eigen::Index>(to.points.size()));
  for (std::size_t i = 0; i < to.points.size(); ++i) {
    data.col(static_cast<Eigen::Index>(i)) = to.points[i].cast<double>();
  }
  const open3d::geometry::KDTreeFlann tree(data);
  const auto n = static_cast<std::int64_t>(from.points.size());
  double squared = 0.0;
  double distance = 0.0;
  double abs_cosine = 0.0;
  double within = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : squared, distance, abs_cosine, within)
  for (std::int64_t i = 0; i < n; ++i) {
    std::vector<int> index(1);
    std::vector<double> d2(1);
    const Eigen::Vector3d q = from.points[static_cast<std::size_t>(i)].cast<double>();
    tree.SearchKNN(q, 1, index, d2);
    const double d = std::sqrt(d2[0]);
    squared += d2[0];
    distance += d;
    abs_cosine += std::abs(static_cast<double>(from.normals[static_cast<std::size_t>(i)].dot(
        to.normals[static_cast<std::size_t>(index[0])])));
    if (d < threshold) within += 1.0;
  }
  return {squared, distance, abs_cosine, within};
}

}  // namespace

GeometryMetrics compare_samples(const SurfaceSamples& model, const SurfaceSamples& reference,
                                double threshold) {
  check_samples(model, "model");
  check_samples(reference, "reference");
  if (!(threshold > 0.0) || !std::isfinite(threshold)) {
    throw InputError("geometry metrics: the F-score threshold must be positive and finite (got " +
                     std::to_string(threshold) + ")");
  }
  const DirectedSums ab = directed(model, reference, threshold);
  const DirectedSums ba = directed(reference, model, threshold);
  const auto na = static_cast<double>(model.points.size());
  const auto nb = static_cast<double>(reference.points.size());
  GeometryMetrics m;
  m.threshold = threshold;
  m.chamfer_l2 = 0.5 * (ab.squared / na + ba.squared / nb);
  m.chamfer_l1 = 0.5 * (ab.distance / na + ba.distance / nb);
  m.normal_consistency = 0.5 * (ab.abs_cosine / na + ba.abs_cosine / nb);
  m.precision = ab.within / na;
  m.recall = ba.within / nb;
  m.fscore =
      m.precision + m.recall > 0.0 ? 2.0 * m.precision * m.recall / (m.precision + m.recall) : 0.0;
  return m;
}

double box_iou(const Bounds& a, const Bounds& b) {
  const auto volume = [](const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
    const Eigen::Vector3d e = (hi - lo).cast<double>().cwiseMax(0.0);
    return e.x() * e.y() * e.z();
  };
  const double va = volume(a.min, a.max);
  const double vb = volume(b.min, b.max);
  if (!(va > 0.0) || !(vb > 0.0)) return 0.0;
  const double vi = volume(a.min.cwiseMax(b.min), a.max.cwiseMin(b.max));
  return vi / (va + vb - vi);
}

Bounds inflate(const Bounds& box, float margin) {
  Bounds out = box;
  out.min.array() -= margin;
  out.max.array() += margin;
  return out;
}

double normal_angle_deg(const Image& normals_a, const Image& foreground_a, const Image& normals_b,
                        const Image& foreground_b) {
  const int h = normals_a.height();
  const int w = normals_a.width();
  const auto same_size = [&](const Image& img, int channels) {
    return !img.empty() && img.height() == h && img.width() == w && img.channels() == channels;
  };
  if (normals_a.empty() || normals_a.channels() != 3 || !same_size(normals_b, 3) ||
      !same_size(foreground_a, 1) || !same_size(foreground_b, 1)) {
    throw InputError(
        "normal angle: needs two H×W×3 normal maps and two H×W×1 foreground masks of one size");
  }
  double sum = 0.0;
  std::size_t count = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!(foreground_a.at(y, x) > 0.5f) || !(foreground_b.at(y, x) > 0.5f)) continue;
      const float* na = normals_a.pixel(y, x);
      const float* nb = normals_b.pixel(y, x);
      const Eigen::Vector3d a(na[0], na[1], na[2]);
      const Eigen::Vector3d b(nb[0], nb[1], nb[2]);
      // atan2(|a × b|, a · b) rather than acos(a · b): acos is ill-conditioned at 0°, where
      // float normals of dot 1 − 1e-7 would read as 0.03° apart.
      sum += std::atan2(a.cross(b).norm(), a.dot(b));
      ++count;
    }
  }
  if (count == 0) return std::numeric_limits<double>::quiet_NaN();
  return sum / static_cast<double>(count) * 180.0 / std::numbers::pi;
}

}  // namespace e3d
