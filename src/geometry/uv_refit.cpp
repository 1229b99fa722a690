#include "geometry/uv_refit.hpp"

#include <open3d/core/Tensor.h>
#include <open3d/t/geometry/RaycastingScene.h>

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace e3d {

namespace {

void check_indices(const std::vector<Eigen::Vector3i>& index_faces, std::size_t count,
                   const char* mesh, const char* what) {
  for (std::size_t f = 0; f < index_faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int i = index_faces[f][k];
      if (i < 0 || static_cast<std::size_t>(i) >= count) {
        throw InputError(std::string("refit_uvs: face ") + std::to_string(f) + " of the " + mesh +
                         " mesh has " + what + " index " + std::to_string(i) +
                         " out of range [0, " + std::to_string(count) + ")");
      }
    }
  }
}

void check_mesh(const Mesh& m, const char* name) {
  if (m.uv_faces.size() != m.faces.size()) {
    throw InputError(std::string("refit_uvs: the ") + name + " mesh has " +
                     std::to_string(m.uv_faces.size()) + " UV faces for " +
                     std::to_string(m.faces.size()) + " faces");
  }
  check_indices(m.faces, m.positions.size(), name, "vertex");
  check_indices(m.uv_faces, m.uvs.size(), name, "UV");
}

// Twice the signed area of a UV triangle (positive: counter-clockwise in (u, v)).
double uv_area2(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  const Eigen::Vector2d e1 = b - a, e2 = c - a;
  return e1.x() * e2.y() - e1.y() * e2.x();
}

// Chart of every UV index of `m` (−1 for UV values no face uses): connected components through
// the UV indices faces share.
std::vector<int> uv_charts(const Mesh& m, std::size_t& chart_count) {
  std::vector<int> parent(m.uvs.size());
  std::iota(parent.begin(), parent.end(), 0);
  const auto find = [&](int i) {
    while (parent[static_cast<std::size_t>(i)] != i) {
      int& p = parent[static_cast<std::size_t>(i)];
      p = parent[static_cast<std::size_t>(p)];
      i = p;
    }
    return i;
  };
  for (const auto& f : m.uv_faces) {
    const int r0 = find(f[0]);
    for (int k = 1; k < 3; ++k) {
      const int r = find(f[k]);
      if (r != r0) parent[static_cast<std::size_t>(r)] = r0;
    }
  }
  std::vector<int> root_chart(m.uvs.size(), -1), chart(m.uvs.size(), -1);
  chart_count = 0;
  for (const auto& f : m.uv_faces) {
    for (int k = 0; k < 3; ++k) {
      const auto i = static_cast<std::size_t>(f[k]);
      int& c = root_chart[static_cast<std::size_t>(find(f[k]))];
      if (c < 0) c = static_cast<int>(chart_count++);
      chart[i] = c;
    }
  }
  return chart;
}

// One term of the least squares: the UV at barycentrics `bary` of simplified face `face` should
// be `uv` (the original's UV at the corresponding point).
struct Row {
  std::uint32_t face = 0;
  std::array<double, 3> bary{};
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();
  Eigen::Vector2d texels{1.0, 1.0};  // texture size (width, height) of its material, or (1, 1)
  double weight = 0.0;               // quadrature weight × face area
};

// The 7-point triangle rule (exact for cubics): corners, edge midpoints, centroid.
constexpr std::array<std::array<double, 3>, 7> kRulePoints = {{{1, 0, 0},
                                                               {0, 1, 0},
                                                               {0, 0, 1},
                                                               {0.5, 0.5, 0},
                                                               {0, 0.5, 0.5},
                                                               {0.5, 0, 0.5},
                                                               {1.0 / 3, 1.0 / 3, 1.0 / 3}}};
constexpr std::array<double, 7> kRuleWeights = {1.0 / 20, 1.0 / 20, 1.0 / 20, 2.0 / 15,
                                                2.0 / 15, 2.0 / 15, 9.0 / 20};

constexpr int kPinRounds = 8;

struct Projection {
  std::uint32_t face = 0;
  std::array<double, 3> bary{};  // of the face's corners 0, 1, 2
  double distance = 0.0;
};

std::vector<Projection> closest_points(const Mesh& m, const std::vector<Eigen::Vector3f>& queries) {
  namespace o3c = open3d::core;
  o3c::Tensor v({static_cast<std::int64_t>(m.positions.size()), 3}, o3c::Float32);
  float* vp = v.GetDataPtr<float>();
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    for (int k = 0; k < 3; ++k) vp[3 * i + static_cast<std::size_t>(k)] = m.positions[i][k];
  }
  o3c::Tensor t({static_cast<std::int64_t>(m.faces.size()), 3}, o3c::UInt32);
  auto* tp = t.GetDataPtr<std::uint32_t>();
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      tp[3 * f + static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(m.faces[f][k]);
    }
  }
  open3d::t::geometry::RaycastingScene scene;
  scene.AddTriangles(v, t);
  o3c::Tensor q({static_cast<std::int64_t>(queries.size()), 3}, o3c::Float32);
  float* qp = q.GetDataPtr<float>();
  for (std::size_t s = 0; s < queries.size(); ++s) {
    for (int k = 0; k < 3; ++k) qp[3 * s + static_cast<std::size_t>(k)] = queries[s][k];
  }
  const auto result = scene.ComputeClosestPoints(q);
  const auto* ids = result.at("primitive_ids").GetDataPtr<std::uint32_t>();
  // Embree's convention, checked by tests/geometry: point = (1 − b1 − b2)·p0 + b1·p1 + b2·p2.
  const auto* bary = result.at("primitive_uvs").GetDataPtr<float>();
  const auto* points = result.at("points").GetDataPtr<float>();
  std::vector<Projection> out(queries.size());
  for (std::size_t s = 0; s < queries.size(); ++s) {
    Projection& p = out[s];
    p.face = ids[s];
    const double b1 = bary[2 * s], b2 = bary[2 * s + 1];
    p.bary = {1.0 - b1 - b2, b1, b2};
    const Eigen::Vector3d c(points[3 * s], points[3 * s + 1], points[3 * s + 2]);
    p.distance = (c - queries[s].cast<double>()).norm();
  }
  return out;
}

}  // namespace

UvRefitReport refit_uvs(const Mesh& original, Mesh& simplified, const UvRefitOptions& options) {
  UvRefitReport report;
  if (!std::isfinite(options.max_distance) || options.max_distance <= 0.0 ||
      !std::isfinite(options.regularization) || options.regularization <= 0.0) {
    throw InputError("refit_uvs: max_distance and regularization must be finite and positive");
  }
  if (!original.has_uvs() || !simplified.has_uvs() || simplified.faces.empty()) return report;
  check_mesh(original, "original");
  check_mesh(simplified, "simplified");
  if (simplified.uvs.size() != original.uvs.size()) {
    throw InputError("refit_uvs: the simplified mesh has " + std::to_string(simplified.uvs.size()) +
                     " UVs, the original " + std::to_string(original.uvs.size()) +
                     "; its uv_faces must index the original's UV list");
  }
  const auto uv_of = [](const Mesh& m, int i) {
    return m.uvs[static_cast<std::size_t>(i)].cast<double>().eval();
  };

  // 1. Charts, and the chart of every simplified face.
  const std::vector<int> chart_of_uv = uv_charts(original, report.charts);
  const auto chart_of = [&](int uv) { return chart_of_uv[static_cast<std::size_t>(uv)]; };
  const std::size_t nf = simplified.faces.size();
  std::vector<int> face_chart(nf, -1);
  for (std::size_t g = 0; g < nf; ++g) {
    const Eigen::Vector3i& f = simplified.uv_faces[g];
    const int c = chart_of(f[0]);
    if (c < 0 || chart_of(f[1]) != c || chart_of(f[2]) != c) {
      throw InputError("refit_uvs: simplified face " + std::to_string(g) +
                       " takes its UVs from two charts of the original (or from UVs the original "
                       "does not use): a seam was broken");
    }
    face_chart[g] = c;
  }
  // Orientation of each chart in the original: the sign of its total signed UV area.
  std::vector<double> chart_area(report.charts, 0.0);
  for (const auto& f : original.uv_faces) {
    chart_area[static_cast<std::size_t>(chart_of(f[0]))] +=
        uv_area2(uv_of(original, f[0]), uv_of(original, f[1]), uv_of(original, f[2]));
  }

  // 2. Samples of the original; 3. their closest points on the simplified mesh, kept as rows of
  // the least squares where they land in their own chart, close enough.
  bool texels = !original.materials.empty();
  for (std::size_t f = 0; f < original.faces.size() && texels; ++f) {
    const int mat = original.material_of(f);
    texels = mat >= 0 && static_cast<std::size_t>(mat) < original.materials.size() &&
             original.materials[static_cast<std::size_t>(mat)].base_color_texture != nullptr;
  }
  report.rms_in_texels = texels;
  std::vector<Eigen::Vector3f> queries;
  std::vector<Row> pending;
  std::vector<int> pending_chart;
  queries.reserve(original.faces.size() * kRulePoints.size());
  pending.reserve(queries.capacity());
  pending_chart.reserve(queries.capacity());
  for (std::size_t f = 0; f < original.faces.size(); ++f) {
    const double area = face_area(original, f);
    if (!(area > 0.0)) continue;
    Eigen::Vector2d size(1.0, 1.0);
    if (texels) {
      const Image& tex =
          *original.materials[static_cast<std::size_t>(original.material_of(f))].base_color_texture;
      size = Eigen::Vector2d(tex.width(), tex.height());
    }
    for (std::size_t r = 0; r < kRulePoints.size(); ++r) {
      Row row;
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k) {
        const double b = kRulePoints[r][static_cast<std::size_t>(k)];
        p += b * original.positions[static_cast<std::size_t>(original.faces[f][k])].cast<double>();
        row.uv += b * uv_of(original, original.uv_faces[f][k]);
      }
      row.texels = size;
      row.weight = kRuleWeights[r] * area;
      queries.push_back(p.cast<float>());
      pending.push_back(row);
      pending_chart.push_back(chart_of(original.uv_faces[f][0]));
    }
  }
  report.samples = queries.size();
  if (queries.empty()) return report;
  const std::vector<Projection> proj = closest_points(simplified, queries);
  const double max_distance =
      options.max_distance * static_cast<double>(bounding_box(original).diagonal());
  std::vector<Row> rows;
  rows.reserve(queries.size());
  for (std::size_t s = 0; s < queries.size(); ++s) {
    if (proj[s].face >= nf) {  // no closest face (only on an empty scene); counted as too far
      ++report.samples_too_far;
    } else if (face_chart[proj[s].face] != pending_chart[s]) {
      ++report.samples_other_chart;
    } else if (!(proj[s].distance <= max_distance)) {
      ++report.samples_too_far;
    } else {
      Row& row = pending[s];
      row.face = proj[s].face;
      row.bary = proj[s].bary;
      rows.push_back(row);
    }
  }
  report.samples_used = rows.size();

  // 4. Unknowns: the UV values the simplified faces use, solved for as offsets D = U − U⁰ from
  // their values on entry (so a map that is already exact stays exactly as it is).
  std::vector<int> var_of_uv(simplified.uvs.size(), -1);
  std::vector<int> uv_of_var;
  for (const auto& f : simplified.uv_faces) {
    for (int k = 0; k < 3; ++k) {
      int& v = var_of_uv[static_cast<std::size_t>(f[k])];
      if (v < 0) {
        v = static_cast<int>(uv_of_var.size());
        uv_of_var.push_back(f[k]);
      }
    }
  }
  const auto nv = static_cast<Eigen::Index>(uv_of_var.size());
  report.uvs_solved = uv_of_var.size();
  Eigen::MatrixX2d u0(nv, 2);
  for (Eigen::Index i = 0; i < nv; ++i) {
    u0.row(i) = uv_of(simplified, uv_of_var[static_cast<std::size_t>(i)]).transpose();
  }
  const auto vars_of = [&](std::uint32_t g) {
    std::array<Eigen::Index, 3> v{};
    for (int k = 0; k < 3; ++k) {
      v[static_cast<std::size_t>(k)] =
          var_of_uv[static_cast<std::size_t>(simplified.uv_faces[g][k])];
    }
    return v;
  };
  const auto at = [&](const Eigen::MatrixX2d& u, const Row& row) {
    const auto v = vars_of(row.face);
    Eigen::Vector2d p = Eigen::Vector2d::Zero();
    for (std::size_t k = 0; k < 3; ++k) p += row.bary[k] * u.row(v[k]).transpose();
    return p;
  };
  const auto residual_rms = [&](const Eigen::MatrixX2d& u) {
    double se = 0.0, wsum = 0.0;
    for (const Row& row : rows) {
      se += row.weight * (at(u, row) - row.uv).cwiseProduct(row.texels).squaredNorm();
      wsum += row.weight;
    }
    return wsum > 0.0 ? std::sqrt(se / wsum) : 0.0;
  };

  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(rows.size() * 9 + 2 * static_cast<std::size_t>(nv));
  Eigen::MatrixX2d rhs = Eigen::MatrixX2d::Zero(nv, 2);
  Eigen::VectorXd diag = Eigen::VectorXd::Zero(nv);
  for (const Row& row : rows) {
    const auto v = vars_of(row.face);
    const Eigen::Vector2d r = row.uv - at(u0, row);
    for (std::size_t a = 0; a < 3; ++a) {
      const double wa = row.weight * row.bary[a];
      for (std::size_t b = 0; b < 3; ++b) triplets.emplace_back(v[a], v[b], wa * row.bary[b]);
      diag[v[a]] += wa * row.bary[a];
      rhs.row(v[a]) += wa * r.transpose();
    }
  }
  double diag_sum = 0.0;
  Eigen::Index with_samples = 0;
  for (Eigen::Index i = 0; i < nv; ++i) {
    if (diag[i] > 0.0) {
      diag_sum += diag[i];
      ++with_samples;
    }
  }
  report.uvs_without_samples = static_cast<std::size_t>(nv - with_samples);
  report.rms_before = report.rms_after = residual_rms(u0);
  if (with_samples == 0) return report;
  const double mean_weight = diag_sum / static_cast<double>(with_samples);
  for (Eigen::Index i = 0; i < nv; ++i)
    triplets.emplace_back(i, i, options.regularization * mean_weight);
  const std::size_t fixed_triplets = triplets.size();

  // 5. Flips. A face is good when its UV area is non-zero with its chart's orientation.
  const auto good = [&](const Eigen::MatrixX2d& u, std::uint32_t g) {
    const auto v = vars_of(g);
    const double a =
        uv_area2(u.row(v[0]).transpose(), u.row(v[1]).transpose(), u.row(v[2]).transpose());
    const double side = chart_area[static_cast<std::size_t>(face_chart[g])] >= 0.0 ? 1.0 : -1.0;
    return side * a > 0.0;
  };
  std::vector<char> good0(nf);
  for (std::size_t g = 0; g < nf; ++g) {
    good0[g] = good(u0, static_cast<std::uint32_t>(g)) ? 1 : 0;
    report.uv_faces_bad_before += good0[g] ? 0 : 1;
  }
  // Solve; where a good face turned bad, pin its corners to their UVs on entry (D = 0, by a
  // penalty 1e6 × the mean weight, then set exactly) and solve again, for a few rounds.
  const double pin_weight = 1e6 * mean_weight;
  std::vector<char> pinned(static_cast<std::size_t>(nv), 0);
  Eigen::MatrixX2d solved;
  for (int round = 0;; ++round) {
    triplets.resize(fixed_triplets);
    for (Eigen::Index i = 0; i < nv; ++i) {
      if (pinned[static_cast<std::size_t>(i)]) triplets.emplace_back(i, i, pin_weight);
    }
    Eigen::SparseMatrix<double> normal(nv, nv);
    normal.setFromTriplets(triplets.begin(), triplets.end());
    const Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(normal);
    if (ldlt.info() != Eigen::Success) {
      throw SolverError("refit_uvs: the normal equations of the UV refit could not be factorised");
    }
    Eigen::MatrixX2d offset = ldlt.solve(rhs);
    if (ldlt.info() != Eigen::Success || !offset.allFinite()) {
      throw SolverError("refit_uvs: the UV refit produced non-finite UVs");
    }
    for (Eigen::Index i = 0; i < nv; ++i) {
      if (pinned[static_cast<std::size_t>(i)]) offset.row(i).setZero();
    }
    solved = u0 + offset;
    std::size_t flipped = 0;
    for (std::size_t g = 0; g < nf; ++g) {
      if (!good0[g] || good(solved, static_cast<std::uint32_t>(g))) continue;
      ++flipped;
      for (const Eigen::Index v : vars_of(static_cast<std::uint32_t>(g))) {
        pinned[static_cast<std::size_t>(v)] = 1;
      }
    }
    if (round == 0) report.uv_faces_flipped = flipped;
    if (flipped == 0 || round + 1 == kPinRounds) break;
    report.pin_rounds = round + 1;
  }

  // Whatever is still flipped after the last round: per chart, the largest step of the offset that
  // turns no good face bad.
  std::vector<std::vector<std::uint32_t>> chart_faces(report.charts);
  for (std::size_t g = 0; g < nf; ++g) {
    chart_faces[static_cast<std::size_t>(face_chart[g])].push_back(static_cast<std::uint32_t>(g));
  }
  Eigen::MatrixX2d result = solved;
  for (std::size_t c = 0; c < report.charts; ++c) {
    const auto& faces = chart_faces[c];
    const auto chart_ok = [&] {
      return std::all_of(faces.begin(), faces.end(),
                         [&](std::uint32_t g) { return !good0[g] || good(result, g); });
    };
    if (chart_ok()) continue;
    std::vector<Eigen::Index> vars;
    for (const std::uint32_t g : faces) {
      for (const Eigen::Index v : vars_of(g)) vars.push_back(v);
    }
    std::sort(vars.begin(), vars.end());
    vars.erase(std::unique(vars.begin(), vars.end()), vars.end());
    double step = 0.0;
    for (const double t : {0.5, 0.25, 0.125, 0.0}) {
      step = t;
      for (const Eigen::Index v : vars) result.row(v) = u0.row(v) + t * (solved.row(v) - u0.row(v));
      if (chart_ok()) break;
    }
    (step > 0.0 ? report.charts_damped : report.charts_kept) += 1;
  }
  for (Eigen::Index i = 0; i < nv; ++i) report.uvs_pinned += pinned[static_cast<std::size_t>(i)];
  for (std::size_t g = 0; g < nf; ++g) {
    report.uv_faces_bad_after += good(result, static_cast<std::uint32_t>(g)) ? 0 : 1;
  }
  report.rms_after = residual_rms(result);
  for (Eigen::Index i = 0; i < nv; ++i) {
    simplified.uvs[static_cast<std::size_t>(uv_of_var[static_cast<std::size_t>(i)])] =
        result.row(i).transpose().cast<float>();
  }
  return report;
}

}  // namespace e3d
