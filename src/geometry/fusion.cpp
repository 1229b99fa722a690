#include "geometry/fusion.hpp"

// Open3D only here: its headers take long to compile.
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <exception>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "geometry/fusion_detail.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

using fusion_detail::area_vector2;
using fusion_detail::check_mesh;
using fusion_detail::compact;
using fusion_detail::corner;
using fusion_detail::island_mask;

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Appends the faces of `part` flagged in `keep` (all without it) to `out`, with all of its
// positions (clean_mesh drops the unused ones). With `normals`, `out` carries normals for every
// face: parts without normals get their face normal on every corner, so the sampler's
// interpolation reproduces the face normal there.
void append_part(Mesh& out, const Mesh& part, const std::vector<char>* keep, bool normals) {
  const Eigen::Vector3i v0 = Eigen::Vector3i::Constant(static_cast<int>(out.positions.size()));
  const Eigen::Vector3i n0 = Eigen::Vector3i::Constant(static_cast<int>(out.normals.size()));
  out.positions.insert(out.positions.end(), part.positions.begin(), part.positions.end());
  if (normals && part.has_normals()) {
    out.normals.insert(out.normals.end(), part.normals.begin(), part.normals.end());
  }
  for (std::size_t f = 0; f < part.faces.size(); ++f) {
    if (keep && !(*keep)[f]) continue;
    out.faces.push_back(part.faces[f] + v0);
    if (!normals) continue;
    if (part.has_normals()) {
      out.normal_faces.push_back(part.normal_faces[f] + n0);
      continue;
    }
    const Eigen::Vector3d a = area_vector2(part, part.faces[f]);
    const double len = a.norm();
    out.normals.push_back(len > 0.0 ? Eigen::Vector3f((a / len).cast<float>())
                                    : Eigen::Vector3f::Zero());
    out.normal_faces.push_back(Eigen::Vector3i::Constant(static_cast<int>(out.normals.size()) - 1));
  }
}

}  // namespace

OrientedPoints sample_oriented_points(const Mesh& mesh, std::int64_t count, std::uint64_t seed) {
  if (count <= 0) {
    throw InputError("sample_oriented_points: the point count must be positive (got " +
                     std::to_string(count) + ")");
  }
  check_mesh(mesh, "sample_oriented_points");
  if (mesh.faces.empty()) {
    throw InputError("sample_oriented_points: the mesh has no faces, nothing to sample");
  }
  const std::size_t nf = mesh.faces.size();
  std::vector<double> cdf(nf);
  double total = 0.0;
  for (std::size_t f = 0; f < nf; ++f) {
    total += 0.5 * area_vector2(mesh, mesh.faces[f]).norm();
    cdf[f] = total;
  }
  if (!(total > 0.0) || !std::isfinite(total)) {
    throw InputError("sample_oriented_points: the mesh has zero (or non-finite) surface area");
  }

  OrientedPoints out;
  const auto n = static_cast<std::size_t>(count);
  out.positions.resize(n);
  out.normals.resize(n);
  // Fixed blocks, each with its own generator: the points do not depend on the thread count.
  constexpr std::size_t kBlock = 1 << 16;
  const std::size_t blocks = (n + kBlock - 1) / kBlock;
  const bool interpolate = mesh.has_normals();
#pragma omp parallel for schedule(dynamic)
  for (std::size_t b = 0; b < blocks; ++b) {
    std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                      static_cast<std::uint32_t>(b), static_cast<std::uint32_t>(b >> 32)};
    std::mt19937_64 rng(seq);
    // 53 random bits to [0, 1): the same on every standard library, unlike the distributions.
    const auto uniform = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
    const std::size_t end = std::min(n, (b + 1) * kBlock);
    for (std::size_t i = b * kBlock; i < end; ++i) {
      const double target = uniform() * total;
      const auto it = std::upper_bound(cdf.begin(), cdf.end(), target);
      const auto f = static_cast<std::size_t>(
          std::min<std::ptrdiff_t>(it - cdf.begin(), static_cast<std::ptrdiff_t>(nf) - 1));
      const Eigen::Vector3i& t = mesh.faces[f];
      // Uniform on the triangle: w = (1 − √u, √u (1 − v), √u v).
      const double su = std::sqrt(uniform());
      const double v = uniform();
      const Eigen::Vector3d w(1.0 - su, su * (1.0 - v), su * v);
      const Eigen::Vector3d p =
          w[0] * corner(mesh, t, 0) + w[1] * corner(mesh, t, 1) + w[2] * corner(mesh, t, 2);
      Eigen::Vector3d nrm = Eigen::Vector3d::Zero();
      if (interpolate) {
        const Eigen::Vector3i& tn = mesh.normal_faces[f];
        for (int k = 0; k < 3; ++k) {
          nrm += w[k] * mesh.normals[static_cast<std::size_t>(tn[k])].cast<double>();
        }
      }
      double len = nrm.norm();
      if (!(len > 1e-12) || !std::isfinite(len)) {
        nrm = area_vector2(mesh, t);
        len = nrm.norm();
      }
      out.positions[i] = p.cast<float>();
      out.normals[i] = (nrm / len).cast<float>();
    }
  }
  return out;
}

Mesh poisson_reconstruct(const OrientedPoints& points, int octree_depth,
                         double density_trim_quantile, int threads) {
  const std::size_t n = points.positions.size();
  if (n < 10) {
    throw InputError("poisson_reconstruct: needs at least 10 oriented points, got " +
                     std::to_string(n));
  }
  if (points.normals.size() != n) {
    throw InputError("poisson_reconstruct: " + std::to_string(points.normals.size()) +
                     " normals for " + std::to_string(n) + " points");
  }
  if (octree_depth < 1 || octree_depth > 12) {
    throw InputError(
        "poisson_reconstruct: octree depth " + std::to_string(octree_depth) +
        " is outside 1..12 (9 is the paper's; each level costs ~4-8x time and memory)");
  }
  if (!(density_trim_quantile >= 0.0 && density_trim_quantile < 1.0)) {
    throw InputError("poisson_reconstruct: density_trim_quantile must be in [0, 1) (0: off)");
  }
  open3d::geometry::PointCloud cloud;
  cloud.points_.resize(n);
  cloud.normals_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!points.positions[i].allFinite() || !points.normals[i].allFinite()) {
      throw InputError("poisson_reconstruct: point " + std::to_string(i) +
                       " has a non-finite position or normal");
    }
    cloud.points_[i] = points.positions[i].cast<double>();
    cloud.normals_[i] = points.normals[i].cast<double>();
  }

  std::shared_ptr<open3d::geometry::TriangleMesh> result;
  std::vector<double> density;
  try {
    std::tie(result, density) = open3d::geometry::TriangleMesh::CreateFromPointCloudPoisson(
        cloud, static_cast<std::size_t>(octree_depth), /*width=*/0.0f, /*scale=*/1.1f,
        /*linear_fit=*/false, threads > 0 ? threads : -1);
  } catch (const std::exception& e) {
    throw BackendError(std::string("poisson_reconstruct: Open3D's screened Poisson failed: ") +
                       e.what());
  }
  if (!result || result->triangles_.empty() || density.size() != result->vertices_.size()) {
    throw BackendError("poisson_reconstruct: Open3D's screened Poisson returned no surface for " +
                       std::to_string(n) + " points at depth " + std::to_string(octree_depth));
  }

  Mesh mesh;
  mesh.positions.resize(result->vertices_.size());
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    mesh.positions[i] = result->vertices_[i].cast<float>();
  }
  mesh.faces.assign(result->triangles_.begin(), result->triangles_.end());

  if (density_trim_quantile > 0.0) {
    std::vector<double> sorted = density;
    const auto q =
        static_cast<std::size_t>(density_trim_quantile * static_cast<double>(sorted.size() - 1));
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(q), sorted.end());
    const double threshold = sorted[q];
    std::vector<char> keep(mesh.faces.size(), 1);
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
      for (int k = 0; k < 3; ++k) {
        if (density[static_cast<std::size_t>(mesh.faces[f][k])] < threshold) keep[f] = 0;
      }
    }
    mesh = compact(mesh, mesh.faces, keep, "fused");
    if (mesh.faces.empty()) {
      throw InputError("poisson_reconstruct: the density trim at quantile " +
                       std::to_string(density_trim_quantile) + " removed every face");
    }
  }
  // Where the indicator function is exactly at the iso-value on an octree corner, the marching
  // cubes emit several vertices at one position with zero-area triangles between them: manifold
  // by index, but pinched once positions are compared (seen at depth 8 on a sphere). Welding them
  // and dropping the collapsed triangles closes the pinch.
  mesh = clean_mesh(mesh, 1e-7, 0.0);
  compute_vertex_normals(mesh);
  return mesh;
}

Mesh fuse_patches(const Mesh& current, std::span<const Camera> views, std::span<const Mesh> patches,
                  const FusionOptions& options, FusionStats* stats) {
  if (current.faces.empty()) {
    throw InputError("fuse_patches: the current mesh has no faces");
  }
  if (!std::isfinite(options.frontal_cosine) || !(options.min_island_fraction >= 0.0) ||
      !std::isfinite(options.min_island_fraction)) {
    throw InputError(
        "fuse_patches: frontal_cosine and min_island_fraction must be finite, "
        "min_island_fraction ≥ 0 (defaults 0.1 and 0.05)");
  }
  if (options.sample_points < 10) {
    throw InputError("fuse_patches: sample_points must be at least 10 (1M by default), got " +
                     std::to_string(options.sample_points));
  }
  if (options.octree_depth < 1 || options.octree_depth > 12) {
    throw InputError("fuse_patches: octree_depth must be in 1..12 (9 by default), got " +
                     std::to_string(options.octree_depth));
  }
  check_mesh(current, "fuse_patches: current mesh");
  for (std::size_t i = 0; i < patches.size(); ++i) {
    check_mesh(patches[i], "fuse_patches: patch " + std::to_string(i));
  }
  FusionStats s;
  s.faces_in = static_cast<std::int64_t>(current.faces.size());

  auto t0 = Clock::now();
  const std::vector<int> seen = frontal_faces(current, views, options.frontal_cosine);
  const Mesh kept = remove_faces(current, seen);
  s.faces_removed = static_cast<std::int64_t>(seen.size());
  s.seconds_remove = seconds_since(t0);

  t0 = Clock::now();
  const double min_island =
      options.min_island_fraction * static_cast<double>(bounding_box(current).diagonal());
  // One concatenation of the kept part of `current` and the patches without their islands; the
  // positions of dropped faces ride along and clean_mesh drops them.
  std::vector<std::vector<char>> island_keep(patches.size());
  bool normals = kept.has_normals();
  std::size_t positions = kept.positions.size(), faces = kept.faces.size();
  for (std::size_t i = 0; i < patches.size(); ++i) {
    std::int64_t dropped = 0;
    island_keep[i] = island_mask(patches[i], min_island, dropped);
    s.patch_faces += static_cast<std::int64_t>(patches[i].faces.size());
    s.patch_faces_dropped += dropped;
    normals = normals || patches[i].has_normals();
    positions += patches[i].positions.size();
    faces += patches[i].faces.size();
  }
  Mesh combined;
  combined.positions.reserve(positions);
  combined.faces.reserve(faces);
  if (normals) {
    combined.normal_faces.reserve(faces);
    combined.normals.reserve(positions);
  }
  append_part(combined, kept, nullptr, normals);
  for (std::size_t i = 0; i < patches.size(); ++i) {
    append_part(combined, patches[i], &island_keep[i], normals);
  }
  island_keep.clear();
  const Mesh cleaned = clean_mesh(combined, options.merge_distance_fraction,
                                  options.min_component_fraction, &s.components_dropped);
  combined = Mesh{};
  s.faces_cleaned = static_cast<std::int64_t>(cleaned.faces.size());
  s.seconds_clean = seconds_since(t0);
  if (cleaned.faces.empty()) {
    throw InputError(
        "fuse_patches: nothing is left to reconstruct after removing the frontal "
        "faces and cleaning (no patch faces and no kept faces of the current mesh)");
  }

  t0 = Clock::now();
  const OrientedPoints points =
      sample_oriented_points(cleaned, options.sample_points, options.seed);
  s.points = static_cast<std::int64_t>(points.positions.size());
  s.seconds_sample = seconds_since(t0);

  t0 = Clock::now();
  Mesh fused = poisson_reconstruct(points, options.octree_depth, options.density_trim_quantile,
                                   options.threads);
  s.seconds_poisson = seconds_since(t0);
  s.faces_out = static_cast<std::int64_t>(fused.faces.size());
  s.vertices_out = static_cast<std::int64_t>(fused.positions.size());

  spdlog::debug(
      "fusion: {} faces in, {} removed; {} patch faces, {} in islands; {} faces after clean "
      "({} components dropped); {} points; {} faces out ({:.2f} + {:.2f} + {:.2f} + {:.2f} s)",
      s.faces_in, s.faces_removed, s.patch_faces, s.patch_faces_dropped, s.faces_cleaned,
      s.components_dropped, s.points, s.faces_out, s.seconds_remove, s.seconds_clean,
      s.seconds_sample, s.seconds_poisson);
  if (stats) *stats = s;
  return fused;
}
}  // namespace e3d
