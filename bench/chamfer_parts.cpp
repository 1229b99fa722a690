// Where two models' Chamfer-L2 against an HQ model differ. Eval's Chamfer (eval/geometry_metrics,
// the HQ's normalized frame, the same samples for the same seed) split into its two directions and
// by material: model → HQ by the model sample's material, HQ → model by the HQ sample's. With
// CELLS=1 also the HQ → model change B − A summed over cells of a tenth of the normalized extent,
// the cells that lose and gain most. Several seeds tell the metric's sampling noise from a change.
// Each seed also prints the Chamfer-L2 to the surfaces themselves: each model's samples against
// the other's triangles (Open3D's RaycastingScene, exact point-to-triangle distance), which has
// no sample-spacing term: the sample-to-sample estimate is biased by the spacing of the samples
// it searches, and resolves differences of a few tenths of a percent only with many samples.
//   bench_chamfer_parts HQ A B [samples = 200000] [seeds = 1]
#include <open3d/core/Tensor.h>
#include <open3d/geometry/KDTreeFlann.h>
#include <open3d/t/geometry/RaycastingScene.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/mesh.hpp"
#include "core/transform.hpp"
#include "eval/geometry_metrics.hpp"
#include "io/mesh_io.hpp"

namespace {

// d² of each sample of `from` to its nearest sample of `to`.
std::vector<double> nearest(const e3d::SurfaceSamples& from, const e3d::SurfaceSamples& to) {
  Eigen::MatrixXd data(3, static_cast<Eigen::Index>(to.points.size()));
  for (std::size_t i = 0; i < to.points.size(); ++i) {
    data.col(static_cast<Eigen::Index>(i)) = to.points[i].cast<double>();
  }
  const open3d::geometry::KDTreeFlann tree(data);
  std::vector<double> out(from.points.size());
  std::vector<int> index(1);
  std::vector<double> d2(1);
  for (std::size_t i = 0; i < from.points.size(); ++i) {
    tree.SearchKNN(Eigen::Vector3d(from.points[i].cast<double>()), 1, index, d2);
    out[i] = d2[0];
  }
  return out;
}

// Exact distances to one mesh's triangles.
class SurfaceDistance {
 public:
  explicit SurfaceDistance(const e3d::Mesh& mesh) {
    namespace core = open3d::core;
    std::vector<float> v;
    for (const Eigen::Vector3f& p : mesh.positions) v.insert(v.end(), {p.x(), p.y(), p.z()});
    std::vector<std::uint32_t> f;
    for (const Eigen::Vector3i& t : mesh.faces) {
      for (int k = 0; k < 3; ++k) f.push_back(static_cast<std::uint32_t>(t[k]));
    }
    const auto nv = static_cast<std::int64_t>(mesh.positions.size());
    const auto nf = static_cast<std::int64_t>(mesh.faces.size());
    scene_.AddTriangles(core::Tensor(v, {nv, 3}, core::Float32),
                        core::Tensor(f, {nf, 3}, core::UInt32));
  }
  // Mean d² of `s`'s points to the triangles.
  double mean_d2(const e3d::SurfaceSamples& s) {
    namespace core = open3d::core;
    std::vector<float> q;
    for (const Eigen::Vector3f& p : s.points) q.insert(q.end(), {p.x(), p.y(), p.z()});
    const core::Tensor d = scene_.ComputeDistance(
        core::Tensor(q, {static_cast<std::int64_t>(s.points.size()), 3}, core::Float32));
    const float* p = d.GetDataPtr<float>();
    double sum = 0.0;
    for (std::size_t i = 0; i < s.points.size(); ++i) sum += double{p[i]} * double{p[i]};
    return sum / static_cast<double>(s.points.size());
  }

 private:
  open3d::t::geometry::RaycastingScene scene_;
};

// Σ d² / N per material of the samples' faces.
std::vector<double> by_material(const e3d::Mesh& mesh, const e3d::SurfaceSamples& s,
                                const std::vector<double>& d2) {
  std::vector<double> sum(std::max<std::size_t>(1, mesh.materials.size()), 0.0);
  for (std::size_t i = 0; i < d2.size(); ++i) {
    sum[static_cast<std::size_t>(mesh.material_of(s.faces[i]))] += d2[i];
  }
  for (double& v : sum) v /= static_cast<double>(d2.size());
  return sum;
}

double total(const std::vector<double>& v) {
  double t = 0.0;
  for (const double x : v) t += x;
  return t;
}

void print_materials(const char* title, const e3d::Mesh& mesh, const std::vector<double>& a,
                     const std::vector<double>& b) {
  std::printf("  %s\n", title);
  for (std::size_t k = 0; k < a.size(); ++k) {
    const std::string name = k < mesh.materials.size() ? mesh.materials[k].name : "";
    std::printf("    %-16s A %.4e  B %.4e  (%+.4e)\n", name.c_str(), a[k], b[k], b[k] - a[k]);
  }
}

void print_cells(const e3d::SurfaceSamples& hq, const std::vector<double>& da,
                 const std::vector<double>& db) {
  std::map<std::array<int, 3>, std::pair<double, int>> cells;
  for (std::size_t i = 0; i < hq.points.size(); ++i) {
    const Eigen::Vector3f& p = hq.points[i];
    auto& c =
        cells[{static_cast<int>(std::floor(p.x() * 10)), static_cast<int>(std::floor(p.y() * 10)),
               static_cast<int>(std::floor(p.z() * 10))}];
    c.first += (db[i] - da[i]) / static_cast<double>(hq.points.size());
    c.second += 1;
  }
  std::vector<std::pair<double, std::array<int, 3>>> order;
  for (const auto& [key, value] : cells) order.emplace_back(value.first, key);
  std::sort(order.begin(), order.end());
  const auto row = [&](const std::pair<double, std::array<int, 3>>& o) {
    std::printf("    %3d %3d %3d  %+.3e  (%d samples)\n", o.second[0], o.second[1], o.second[2],
                o.first, cells[o.second].second);
  };
  std::printf("  HQ -> model by cell (x y z in tenths of the extent), B − A, most lost:\n");
  for (std::size_t j = 0; j < std::min<std::size_t>(6, order.size()); ++j) {
    row(order[order.size() - 1 - j]);
  }
  std::printf("  most gained:\n");
  for (std::size_t j = 0; j < std::min<std::size_t>(3, order.size()); ++j) row(order[j]);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s HQ A B [samples] [seeds]\n", argv[0]);
    return 2;
  }
  e3d::Mesh hq = e3d::read_mesh(argv[1]);
  e3d::Mesh a = e3d::read_mesh(argv[2]);
  e3d::Mesh b = e3d::read_mesh(argv[3]);
  const int count = argc > 4 ? std::atoi(argv[4]) : 200000;
  const int seeds = argc > 5 ? std::atoi(argv[5]) : 1;
  const e3d::Similarity t = e3d::normalization_of(hq);
  for (e3d::Mesh* m : {&hq, &a, &b}) e3d::apply_similarity(*m, t);
  std::printf("%s: A %s, B %s; %d samples per model\n", argv[1], argv[2], argv[3], count);
  SurfaceDistance to_hq(hq), to_a(a), to_b(b);
  for (int seed = 0; seed < seeds; ++seed) {
    const auto s = static_cast<std::uint64_t>(seed);
    const e3d::SurfaceSamples sh = e3d::sample_surface(hq, count, s);
    const e3d::SurfaceSamples sa = e3d::sample_surface(a, count, s);
    const e3d::SurfaceSamples sb = e3d::sample_surface(b, count, s);
    const std::vector<double> a_h = nearest(sa, sh);
    const std::vector<double> b_h = nearest(sb, sh);
    const std::vector<double> h_a = nearest(sh, sa);
    const std::vector<double> h_b = nearest(sh, sb);
    const std::vector<double> ma = by_material(a, sa, a_h);
    const std::vector<double> mb = by_material(b, sb, b_h);
    const std::vector<double> ha = by_material(hq, sh, h_a);
    const std::vector<double> hb = by_material(hq, sh, h_b);
    std::printf("seed %d\n", seed);
    if (a.materials.size() == b.materials.size()) {
      print_materials("model -> HQ, Σ d² / N by the model's material:", a, ma, mb);
    }
    print_materials("HQ -> model, Σ d² / N by the HQ's material:", hq, ha, hb);
    if (std::getenv("CELLS")) print_cells(sh, h_a, h_b);
    const double ca = 0.5 * (total(ma) + total(ha));
    const double cb = 0.5 * (total(mb) + total(hb));
    std::printf("  Chamfer-L2 A %.5e  B %.5e  (%+.2f%%); model -> HQ %+.3e, HQ -> model %+.3e\n",
                ca, cb, 100.0 * (cb / ca - 1.0), total(mb) - total(ma), total(hb) - total(ha));
    const double surface_a = 0.5 * (to_hq.mean_d2(sa) + to_a.mean_d2(sh));
    const double surface_b = 0.5 * (to_hq.mean_d2(sb) + to_b.mean_d2(sh));
    std::printf("  to the surfaces: Chamfer-L2 A %.5e  B %.5e  (%+.2f%%)\n", surface_a, surface_b,
                100.0 * (surface_b / surface_a - 1.0));
  }
  return 0;
}
