// Rasterization of a bake target (texture/bake_detail.hpp): which texels each UV triangle
// covers, and their colour from the source.

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <deque>
#include <exception>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "render/texture_sample.hpp"
#include "texture/bake_detail.hpp"

namespace e3d::bake_detail {
namespace {

// Texels whose centre lies within this distance (texels) of a UV triangle are covered by it: the
// conservative margin that gives the texels cut by a chart's border a colour of their own
// (a bilinear lookup inside the triangle reads them).
constexpr double kCoverRadius = 0.5;
// Rows per rasterization block: each block is rasterized and coloured by one thread, and only
// writes its own rows, so no two threads touch the same texel.
constexpr int kBlockRows = 16;
// Keep-input-UVs with repeat / mirror UVs: refuse layouts whose triangles' texel bounding boxes
// add up to more than this many copies of the texture (hostile or absurd UVs).
constexpr double kMaxTileArea = 64.0;

double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Squared distance from p to triangle (a, b, c) and the barycentrics of the closest point (so
// they are clamped to the triangle). Degenerate triangles (zero UV area) reduce to their edges.
double closest_on_triangle(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                           const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                           std::array<double, 3>& w) {
  const double d = cross2(b - a, c - a);
  if (std::abs(d) > 1e-12) {
    const double lb = cross2(p - a, c - a) / d;
    const double lc = cross2(b - a, p - a) / d;
    const double la = 1.0 - lb - lc;
    if (la >= 0.0 && lb >= 0.0 && lc >= 0.0) {
      w = {la, lb, lc};
      return 0.0;
    }
  }
  const std::array<const Eigen::Vector2d*, 3> v = {&a, &b, &c};
  double best = std::numeric_limits<double>::infinity();
  for (int e = 0; e < 3; ++e) {
    const Eigen::Vector2d& s = *v[e];
    const Eigen::Vector2d& t = *v[(e + 1) % 3];
    const Eigen::Vector2d st = t - s;
    const double len2 = st.squaredNorm();
    const double u = len2 > 0.0 ? std::clamp((p - s).dot(st) / len2, 0.0, 1.0) : 0.0;
    const double d2 = (p - (s + u * st)).squaredNorm();
    if (d2 < best) {
      best = d2;
      w = {0.0, 0.0, 0.0};
      w[e] = 1.0 - u;
      w[(e + 1) % 3] = u;
    }
  }
  return best;
}

int wrap_coord(int i, int size, bool wrap, WrapMode mode) {
  if (!wrap) return (i >= 0 && i < size) ? i : -1;
  return wrap_texel(i, size, mode);
}

}  // namespace

// Rasterizes the target's faces (texel centres within kCoverRadius of a UV triangle, barycentrics
// clamped to it; where several triangles reach a texel the nearest wins, then the lowest face
// index), then colours every covered texel by the source at its surface point and normal.
RasterResult rasterize_and_color(const Mesh& mesh, const CornerNormals& normals,
                                 const BakeTarget& target, const SurfaceColorSource& source,
                                 int threads) {
  const int W = target.width;
  const int H = target.height;
  const int blocks = (H + kBlockRows - 1) / kBlockRows;

  // Triangles in texel coordinates and their unwrapped texel bounding boxes.
  struct TexTri {
    Eigen::Vector2d p[3];
    int x0, x1, y0, y1;  // inclusive texel range
  };
  std::vector<TexTri> tris(target.faces.size());
  double work = 0.0;
  for (std::size_t k = 0; k < target.faces.size(); ++k) {
    const Eigen::Vector3i& t = mesh.uv_faces[static_cast<std::size_t>(target.faces[k])];
    TexTri& tri = tris[k];
    Eigen::Vector2d lo(std::numeric_limits<double>::infinity(),
                       std::numeric_limits<double>::infinity());
    Eigen::Vector2d hi = -lo;
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector2f& uv = mesh.uvs[static_cast<std::size_t>(t[c])];
      tri.p[c] = {static_cast<double>(uv.x()) * W, static_cast<double>(uv.y()) * H};
      lo = lo.cwiseMin(tri.p[c]);
      hi = hi.cwiseMax(tri.p[c]);
    }
    // Texel x is reached when its centre x + 0.5 lies within the radius of [lo, hi].
    double x0 = std::floor(lo.x() - kCoverRadius - 0.5),
           x1 = std::ceil(hi.x() + kCoverRadius - 0.5);
    double y0 = std::floor(lo.y() - kCoverRadius - 0.5),
           y1 = std::ceil(hi.y() + kCoverRadius - 0.5);
    if (!target.wrap.wrap) {
      x0 = std::max(x0, 0.0), x1 = std::min(x1, W - 1.0);
      y0 = std::max(y0, 0.0), y1 = std::min(y1, H - 1.0);
    }
    if (x0 > x1 || y0 > y1) {
      tri.x0 = 0, tri.x1 = -1, tri.y0 = 0, tri.y1 = -1;
      continue;
    }
    work += (x1 - x0 + 1.0) * (y1 - y0 + 1.0);
    if (target.wrap.wrap && work > kMaxTileArea * W * H + 64.0 * static_cast<double>(tris.size())) {
      throw InputError("bake: the UV triangles span more than " +
                       std::to_string(static_cast<int>(kMaxTileArea)) + " copies of the " +
                       std::to_string(W) + "×" + std::to_string(H) +
                       " texture (UVs far outside [0, 1]); bake into a new atlas instead");
    }
    tri.x0 = static_cast<int>(x0), tri.x1 = static_cast<int>(x1);
    tri.y0 = static_cast<int>(y0), tri.y1 = static_cast<int>(y1);
  }

  // Bin triangles into the row blocks that their (wrapped) rows fall in, in face order.
  std::vector<std::vector<int>> bins(static_cast<std::size_t>(blocks));
  for (std::size_t k = 0; k < tris.size(); ++k) {
    const TexTri& tri = tris[k];
    if (tri.y0 > tri.y1) continue;
    const int period = target.wrap.v == WrapMode::kMirror ? 2 * H : H;
    if (target.wrap.wrap && target.wrap.v != WrapMode::kClamp && tri.y1 - tri.y0 + 1 >= period) {
      for (auto& bin : bins) bin.push_back(static_cast<int>(k));
      continue;
    }
    int last = -1;
    for (int y = tri.y0; y <= tri.y1; ++y) {
      const int wy = wrap_coord(y, H, target.wrap.wrap, target.wrap.v);
      if (wy < 0) continue;
      const int b = wy / kBlockRows;
      if (b != last) {
        auto& bin = bins[static_cast<std::size_t>(b)];
        if (bin.empty() || bin.back() != static_cast<int>(k)) bin.push_back(static_cast<int>(k));
        last = b;
      }
    }
  }

  RasterResult r;
  r.rgba = Image(H, W, 4, 0.0f);
  r.covered = Image(H, W, 1, 0.0f);
  const int nt = thread_count(threads);
  // Per block, the (face, Σ rgb and count of its seen texels) it met, merged in block order
  // afterwards, so that the sums do not depend on which thread ran which block.
  std::vector<std::vector<std::pair<int, Eigen::Vector4d>>> block_face_color(
      static_cast<std::size_t>(blocks));
  std::vector<std::vector<std::int64_t>> unseen_texel(static_cast<std::size_t>(blocks));
  std::vector<std::vector<int>> unseen_face(static_cast<std::size_t>(blocks));
  std::int64_t covered_total = 0;
  std::exception_ptr error;
  std::atomic<bool> failed{false};

#pragma omp parallel num_threads(nt) reduction(+ : covered_total)
  {
    const std::size_t block_texels = static_cast<std::size_t>(kBlockRows) * W;
    std::vector<int> face(block_texels);
    std::vector<float> dist(block_texels);
    std::vector<std::array<float, 3>> bary(block_texels);
    std::vector<Eigen::Vector3f> points, nrm;
    std::vector<Eigen::Vector4f> colors;
    std::vector<std::int64_t> texel_of;
    std::vector<int> texel_face;
    std::vector<Eigen::Vector4d> face_sum(mesh.faces.size(), Eigen::Vector4d::Zero());
    std::vector<int> touched;

    // One block: rasterize its rows, colour its covered texels. An exception (from the source)
    // must not leave the parallel region: the first one is kept and rethrown after it.
    const auto process_block = [&](int b) {
      const int by0 = b * kBlockRows;
      const int by1 = std::min(H, by0 + kBlockRows);
      std::fill(face.begin(), face.end(), -1);
      std::fill(dist.begin(), dist.end(), std::numeric_limits<float>::infinity());
      for (const int k : bins[static_cast<std::size_t>(b)]) {
        const TexTri& tri = tris[static_cast<std::size_t>(k)];
        // Unwrapped, only the block's own rows can land in it.
        const int ya = target.wrap.wrap ? tri.y0 : std::max(tri.y0, by0);
        const int yb = target.wrap.wrap ? tri.y1 : std::min(tri.y1, by1 - 1);
        for (int y = ya; y <= yb; ++y) {
          const int wy = wrap_coord(y, H, target.wrap.wrap, target.wrap.v);
          if (wy < by0 || wy >= by1) continue;
          for (int x = tri.x0; x <= tri.x1; ++x) {
            const int wx = wrap_coord(x, W, target.wrap.wrap, target.wrap.u);
            if (wx < 0) continue;
            std::array<double, 3> w;
            const double d2 =
                closest_on_triangle({x + 0.5, y + 0.5}, tri.p[0], tri.p[1], tri.p[2], w);
            if (d2 > kCoverRadius * kCoverRadius + 1e-9) continue;
            const std::size_t i =
                static_cast<std::size_t>(wy - by0) * W + static_cast<std::size_t>(wx);
            if (d2 < dist[i]) {
              dist[i] = static_cast<float>(d2);
              face[i] = target.faces[static_cast<std::size_t>(k)];
              bary[i] = {static_cast<float>(w[0]), static_cast<float>(w[1]),
                         static_cast<float>(w[2])};
            }
          }
        }
      }

      // Surface point and normal of every covered texel, then one colour batch per block.
      points.clear(), nrm.clear(), texel_of.clear(), texel_face.clear();
      for (int y = by0; y < by1; ++y) {
        for (int x = 0; x < W; ++x) {
          const std::size_t i = static_cast<std::size_t>(y - by0) * W + static_cast<std::size_t>(x);
          const int f = face[i];
          if (f < 0) continue;
          const Eigen::Vector3i& pf = mesh.faces[static_cast<std::size_t>(f)];
          const Eigen::Vector3i& nf = normals.faces[static_cast<std::size_t>(f)];
          const auto& w = bary[i];
          Eigen::Vector3f p = Eigen::Vector3f::Zero(), n = Eigen::Vector3f::Zero();
          for (int c = 0; c < 3; ++c) {
            p += w[static_cast<std::size_t>(c)] * mesh.positions[static_cast<std::size_t>(pf[c])];
            n += w[static_cast<std::size_t>(c)] * normals.normals[static_cast<std::size_t>(nf[c])];
          }
          const float len = n.norm();
          if (len > 1e-12f && std::isfinite(len)) {
            n /= len;
          } else {
            n = face_normal(mesh, static_cast<std::size_t>(f));
            if (n.squaredNorm() == 0.0f) n = Eigen::Vector3f::UnitZ();
          }
          points.push_back(p);
          nrm.push_back(n);
          texel_of.push_back(static_cast<std::int64_t>(y) * W + x);
          texel_face.push_back(f);
        }
      }
      colors.assign(points.size(), Eigen::Vector4f::Zero());
      if (!points.empty()) source.colors(points, nrm, colors);
      covered_total += static_cast<std::int64_t>(points.size());
      float* rgba = r.rgba.data().data();
      float* cov = r.covered.data().data();
      for (std::size_t j = 0; j < points.size(); ++j) {
        const std::int64_t t = texel_of[j];
        cov[t] = 1.0f;
        const Eigen::Vector4f& c = colors[j];
        if (c.w() > 0.0f && c.allFinite()) {
          for (int ch = 0; ch < 3; ++ch) rgba[4 * t + ch] = c[ch];
          rgba[4 * t + 3] = 1.0f;
          auto& fc = face_sum[static_cast<std::size_t>(texel_face[j])];
          if (fc.w() == 0.0) touched.push_back(texel_face[j]);
          fc += Eigen::Vector4d(c.x(), c.y(), c.z(), 1.0);
        } else {
          unseen_texel[static_cast<std::size_t>(b)].push_back(t);
          unseen_face[static_cast<std::size_t>(b)].push_back(texel_face[j]);
        }
      }
      auto& out = block_face_color[static_cast<std::size_t>(b)];
      for (const int f : touched) {
        out.emplace_back(f, face_sum[static_cast<std::size_t>(f)]);
        face_sum[static_cast<std::size_t>(f)].setZero();
      }
      touched.clear();
    };
#pragma omp for schedule(dynamic, 1)
    for (int b = 0; b < blocks; ++b) {
      if (failed.load(std::memory_order_relaxed)) continue;
      try {
        process_block(b);
      } catch (...) {
#pragma omp critical(e3d_bake_error)
        if (!error) error = std::current_exception();
        failed = true;
      }
    }
  }
  if (error) std::rethrow_exception(error);

  r.covered_texels = covered_total;
  r.face_color.assign(mesh.faces.size(), Eigen::Vector4d::Zero());
  for (const auto& list : block_face_color) {
    for (const auto& [f, sum] : list) r.face_color[static_cast<std::size_t>(f)] += sum;
  }
  for (int b = 0; b < blocks; ++b) {
    const auto& ut = unseen_texel[static_cast<std::size_t>(b)];
    const auto& uf = unseen_face[static_cast<std::size_t>(b)];
    r.unseen_texel.insert(r.unseen_texel.end(), ut.begin(), ut.end());
    r.unseen_face.insert(r.unseen_face.end(), uf.begin(), uf.end());
  }
  return r;
}

}  // namespace e3d::bake_detail
