#include "texture/bake.hpp"

#include <omp.h>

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

namespace e3d {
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
// Colour of texels no seen surface can reach (the source saw nothing at all).
constexpr float kNoColor = 0.5f;

int thread_count(int threads) { return threads > 0 ? threads : omp_get_max_threads(); }

// Where a texel coordinate outside the image goes: wrapped by a material's wrap mode, or dropped
// (a baked atlas lies inside [0, 1]).
struct TexelWrap {
  bool wrap = false;
  WrapMode u = WrapMode::kClamp;
  WrapMode v = WrapMode::kClamp;
};

// The texture being baked: its size, wrap, and the faces drawn into it.
struct BakeTarget {
  int width = 0;
  int height = 0;
  TexelWrap wrap;
  std::vector<int> faces;  // mesh faces to rasterize, ascending
};

// One normal per face corner: the mesh's own, or smooth vertex normals.
struct CornerNormals {
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3i> faces;
};

// What the rasterization pass leaves for the fills.
struct RasterResult {
  Image rgba;     // H×W×4: source colour with alpha 1 where seen, 0 elsewhere
  Image covered;  // H×W×1: 1 on covered texels
  std::vector<std::int64_t> unseen_texel;   // covered texels the source gave no colour
  std::vector<int> unseen_face;             // their face
  std::vector<Eigen::Vector4d> face_color;  // per mesh face: Σ rgb of its seen texels, count
  std::int64_t covered_texels = 0;
};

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

void check_mesh(const Mesh& mesh, const char* what) {
  if (mesh.faces.empty()) {
    throw InputError(std::string(what) + ": the mesh has no faces; nothing to bake");
  }
  if (!mesh.has_uvs()) {
    throw InputError(std::string(what) +
                     ": the mesh has no UVs (uv_faces is empty); build an atlas first "
                     "(texture/atlas.hpp) or bake into a new atlas with make_export_mesh");
  }
  if (mesh.uv_faces.size() != mesh.faces.size()) {
    throw InputError(std::string(what) + ": uv_faces has " + std::to_string(mesh.uv_faces.size()) +
                     " entries for " + std::to_string(mesh.faces.size()) + " faces");
  }
  const auto in_range = [](const Eigen::Vector3i& f, std::size_t n) {
    return f.minCoeff() >= 0 && static_cast<std::size_t>(f.maxCoeff()) < n;
  };
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    if (!in_range(mesh.faces[f], mesh.positions.size()) ||
        !in_range(mesh.uv_faces[f], mesh.uvs.size())) {
      throw InputError(std::string(what) + ": face " + std::to_string(f) +
                       " has a position or UV index out of range");
    }
  }
  if (mesh.has_normals()) {
    if (mesh.normal_faces.size() != mesh.faces.size()) {
      throw InputError(std::string(what) + ": normal_faces and faces differ in size");
    }
    for (const auto& f : mesh.normal_faces) {
      if (!in_range(f, mesh.normals.size())) {
        throw InputError(std::string(what) + ": a normal index is out of range");
      }
    }
  }
  if (!mesh.face_materials.empty() && mesh.face_materials.size() != mesh.faces.size()) {
    throw InputError(std::string(what) + ": face_materials and faces differ in size");
  }
  for (const auto& p : mesh.positions) {
    if (!p.allFinite()) throw InputError(std::string(what) + ": a position is NaN or infinite");
  }
  for (const auto& t : mesh.uvs) {
    if (!t.allFinite()) throw InputError(std::string(what) + ": a UV is NaN or infinite");
  }
}

void check_options(const BakeOptions& options, const char* what) {
  if (options.resolution <= 0 || static_cast<double>(options.resolution) * options.resolution >
                                     static_cast<double>(Image::kMaxPixels)) {
    throw InputError(std::string(what) + ": texture resolution " +
                     std::to_string(options.resolution) + " is outside 1 … 16384");
  }
  if (options.padding_passes < 0) {
    throw InputError(std::string(what) + ": padding_passes must be ≥ 0, got " +
                     std::to_string(options.padding_passes));
  }
  if (options.threads < 0) {
    throw InputError(std::string(what) + ": threads must be ≥ 0 (0: all)");
  }
}

CornerNormals corner_normals(const Mesh& mesh) {
  if (mesh.has_normals()) return {mesh.normals, mesh.normal_faces};
  Mesh bare;
  bare.positions = mesh.positions;
  bare.faces = mesh.faces;
  compute_vertex_normals(bare);
  return {std::move(bare.normals), std::move(bare.normal_faces)};
}

int wrap_coord(int i, int size, bool wrap, WrapMode mode) {
  if (!wrap) return (i >= 0 && i < size) ? i : -1;
  return wrap_texel(i, size, mode);
}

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

// 8-neighbour dilation into texels with target[i] != 0 and alpha 0, up to `passes` passes
// (negative: until nothing changes). Each pass gives every such texel that has a set neighbour
// (alpha > 0 before the pass) the mean RGB of those neighbours and alpha 1. Only the moving front
// is visited, so 100 passes over a 4096² atlas cost about the texels they fill.
std::int64_t dilate(Image& rgba, std::vector<std::uint8_t> target, int passes, int threads) {
  const int W = rgba.width();
  const int H = rgba.height();
  const int nt = thread_count(threads);
  float* px = rgba.data().data();
  const auto is_set = [&](std::int64_t i) { return px[4 * i + 3] > 0.0f; };
  // target: 0 not fillable, 1 fillable, 2 fillable and queued in the next front.
  // The first front is marked in parallel (each row writes only its own entries) and collected
  // in texel order.
#pragma omp parallel for schedule(static) num_threads(nt)
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const std::int64_t i = static_cast<std::int64_t>(y) * W + x;
      if (target[static_cast<std::size_t>(i)] == 0 || is_set(i)) continue;
      bool near = false;
      for (int dy = -1; dy <= 1 && !near; ++dy) {
        for (int dx = -1; dx <= 1 && !near; ++dx) {
          const int nx = x + dx, ny = y + dy;
          if ((dx || dy) && nx >= 0 && nx < W && ny >= 0 && ny < H) {
            near = is_set(static_cast<std::int64_t>(ny) * W + nx);
          }
        }
      }
      if (near) target[static_cast<std::size_t>(i)] = 2;
    }
  }
  std::vector<std::int64_t> front;
  for (std::size_t i = 0; i < target.size(); ++i) {
    if (target[i] == 2) front.push_back(static_cast<std::int64_t>(i));
  }
  std::int64_t filled = 0;
  std::vector<Eigen::Vector3f> value;
  std::vector<std::int64_t> next;
  for (int pass = 0; !front.empty() && (passes < 0 || pass < passes); ++pass) {
    value.resize(front.size());
    const auto count = static_cast<std::int64_t>(front.size());
#pragma omp parallel for schedule(static) num_threads(nt) if (count > 4096)
    for (std::int64_t k = 0; k < count; ++k) {
      const int x = static_cast<int>(front[k] % W), y = static_cast<int>(front[k] / W);
      Eigen::Vector3f sum = Eigen::Vector3f::Zero();
      int n = 0;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int nx = x + dx, ny = y + dy;
          if ((dx || dy) && nx >= 0 && nx < W && ny >= 0 && ny < H) {
            const std::int64_t j = static_cast<std::int64_t>(ny) * W + nx;
            if (is_set(j)) {
              sum += Eigen::Vector3f(px[4 * j], px[4 * j + 1], px[4 * j + 2]);
              ++n;
            }
          }
        }
      }
      value[k] = sum / static_cast<float>(std::max(n, 1));
    }
    next.clear();
    for (std::size_t k = 0; k < front.size(); ++k) {
      const std::int64_t i = front[k];
      for (int ch = 0; ch < 3; ++ch) px[4 * i + ch] = value[k][ch];
      px[4 * i + 3] = 1.0f;
    }
    filled += static_cast<std::int64_t>(front.size());
    for (const std::int64_t i : front) {
      const int x = static_cast<int>(i % W), y = static_cast<int>(i / W);
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int nx = x + dx, ny = y + dy;
          if (nx < 0 || nx >= W || ny < 0 || ny >= H) continue;
          const std::int64_t j = static_cast<std::int64_t>(ny) * W + nx;
          auto& t = target[static_cast<std::size_t>(j)];
          if (t == 1 && !is_set(j)) {
            t = 2;
            next.push_back(j);
          }
        }
      }
    }
    front.swap(next);
  }
  return filled;
}

std::vector<std::uint8_t> fill_targets(const Image& rgba, const Image& covered, bool inside) {
  std::vector<std::uint8_t> target(rgba.pixel_count(), 0);
  const float* c = covered.data().data();
  const float* px = rgba.data().data();
  for (std::size_t i = 0; i < target.size(); ++i) {
    target[i] = ((c[i] > 0.5f) == inside && px[4 * i + 3] == 0.0f) ? 1 : 0;
  }
  return target;
}

// Covered texels still without colour after the in-region fill take the colour of the nearest
// texel with alpha > 0 anywhere in the image (Euclidean, cv::distanceTransform with labels), or
// kNoColor when there is none.
void fill_anywhere(Image& rgba, const Image& covered) {
  const int W = rgba.width(), H = rgba.height();
  float* px = rgba.data().data();
  const float* cov = covered.data().data();
  bool any_left = false, any_set = false;
  cv::Mat todo(H, W, CV_8U);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * W + x;
      const bool set = px[4 * i + 3] > 0.0f;
      any_set |= set;
      any_left |= !set && cov[i] > 0.5f;
      todo.at<std::uint8_t>(y, x) = set ? 0 : 1;
    }
  }
  if (!any_left) return;
  if (!any_set) {
    for (std::size_t i = 0; i < rgba.pixel_count(); ++i) {
      if (cov[i] > 0.5f) px[4 * i] = px[4 * i + 1] = px[4 * i + 2] = kNoColor, px[4 * i + 3] = 1.0f;
    }
    return;
  }
  cv::Mat dist, labels;
  cv::distanceTransform(todo, dist, labels, cv::DIST_L2, cv::DIST_MASK_5, cv::DIST_LABEL_PIXEL);
  std::vector<std::int64_t> texel_of_label;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      if (todo.at<std::uint8_t>(y, x) != 0) continue;
      const int l = labels.at<int>(y, x);
      if (l >= static_cast<int>(texel_of_label.size())) {
        texel_of_label.resize(static_cast<std::size_t>(l) + 1, -1);
      }
      texel_of_label[static_cast<std::size_t>(l)] = static_cast<std::int64_t>(y) * W + x;
    }
  }
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * W + x;
      if (px[4 * i + 3] > 0.0f || cov[i] <= 0.5f) continue;
      const int l = labels.at<int>(y, x);
      const std::int64_t s = l >= 0 && l < static_cast<int>(texel_of_label.size())
                                 ? texel_of_label[static_cast<std::size_t>(l)]
                                 : -1;
      for (int ch = 0; ch < 3; ++ch) px[4 * i + ch] = s >= 0 ? px[4 * s + ch] : kNoColor;
      px[4 * i + 3] = 1.0f;
    }
  }
}

// Mesh-space fill for covered regions of the texture that hold no seen texel at all (a chart the
// views never saw): every face without a seen texel takes the mean colour of the nearest face
// (in edge hops over the adjacency of the target's faces) that has one. Texels of faces that no
// seen face reaches are left for fill_anywhere.
void fill_from_faces(const Mesh& mesh, const BakeTarget& target, RasterResult& r) {
  float* px = r.rgba.data().data();
  bool any_left = false;
  for (const std::int64_t t : r.unseen_texel) any_left |= px[4 * t + 3] == 0.0f;
  if (!any_left) return;

  // Face adjacency through shared edges, within the target's faces. Vertices are welded by their
  // coordinates first: glTF files split positions along UV seams, which are exactly where one
  // chart has to reach the next.
  std::vector<int> order(mesh.positions.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  const auto less = [&](int a, int b) {
    const auto& p = mesh.positions[static_cast<std::size_t>(a)];
    const auto& q = mesh.positions[static_cast<std::size_t>(b)];
    return std::tie(p.x(), p.y(), p.z()) < std::tie(q.x(), q.y(), q.z());
  };
  std::sort(order.begin(), order.end(), less);
  std::vector<int> weld(mesh.positions.size());
  for (std::size_t k = 0; k < order.size(); ++k) {
    const bool same = k > 0 && !less(order[k - 1], order[k]);
    weld[static_cast<std::size_t>(order[k])] =
        same ? weld[static_cast<std::size_t>(order[k - 1])] : static_cast<int>(k);
  }
  std::vector<std::pair<std::uint64_t, int>> edges;
  edges.reserve(3 * target.faces.size());
  for (const int f : target.faces) {
    const Eigen::Vector3i& face = mesh.faces[static_cast<std::size_t>(f)];
    const Eigen::Vector3i v(weld[static_cast<std::size_t>(face[0])],
                            weld[static_cast<std::size_t>(face[1])],
                            weld[static_cast<std::size_t>(face[2])]);
    for (int e = 0; e < 3; ++e) {
      if (v[e] == v[(e + 1) % 3]) continue;
      const auto a = static_cast<std::uint64_t>(std::min(v[e], v[(e + 1) % 3]));
      const auto b = static_cast<std::uint64_t>(std::max(v[e], v[(e + 1) % 3]));
      edges.emplace_back((a << 32) | b, f);
    }
  }
  std::sort(edges.begin(), edges.end());
  std::vector<std::vector<int>> adjacent(mesh.faces.size());
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j].first == edges[i].first) ++j;
    for (std::size_t a = i; a < j; ++a) {
      for (std::size_t b = i; b < j; ++b) {
        if (a != b) adjacent[static_cast<std::size_t>(edges[a].second)].push_back(edges[b].second);
      }
    }
    i = j;
  }
  // Multi-source BFS from the faces that have seen texels.
  std::vector<int> origin(mesh.faces.size(), -1);
  std::deque<int> queue;
  for (const int f : target.faces) {
    if (r.face_color[static_cast<std::size_t>(f)].w() > 0.0) {
      origin[static_cast<std::size_t>(f)] = f;
      queue.push_back(f);
    }
  }
  while (!queue.empty()) {
    const int f = queue.front();
    queue.pop_front();
    for (const int g : adjacent[static_cast<std::size_t>(f)]) {
      if (origin[static_cast<std::size_t>(g)] < 0) {
        origin[static_cast<std::size_t>(g)] = origin[static_cast<std::size_t>(f)];
        queue.push_back(g);
      }
    }
  }
  for (std::size_t k = 0; k < r.unseen_texel.size(); ++k) {
    const std::int64_t t = r.unseen_texel[k];
    if (px[4 * t + 3] > 0.0f) continue;
    const int o = origin[static_cast<std::size_t>(r.unseen_face[k])];
    if (o < 0) continue;
    const Eigen::Vector4d& c = r.face_color[static_cast<std::size_t>(o)];
    for (int ch = 0; ch < 3; ++ch) px[4 * t + ch] = static_cast<float>(c[ch] / c.w());
    px[4 * t + 3] = 1.0f;
  }
}

// The whole bake of one target: rasterize and colour, fill the unseen texels (in-region dilation,
// then mesh adjacency, then nearest anywhere), pad.
Image bake_target(const Mesh& mesh, const CornerNormals& normals, const BakeTarget& target,
                  const SurfaceColorSource& source, const BakeOptions& options, BakeStats& stats) {
  const auto t0 = std::chrono::steady_clock::now();
  RasterResult r = rasterize_and_color(mesh, normals, target, source, options.threads);
  stats.covered_texels += r.covered_texels;
  stats.unseen_texels += static_cast<std::int64_t>(r.unseen_texel.size());
  const auto t1 = std::chrono::steady_clock::now();
  if (options.fill_unseen && !r.unseen_texel.empty()) {
    dilate(r.rgba, fill_targets(r.rgba, r.covered, true), -1, options.threads);
    fill_from_faces(mesh, target, r);
    fill_anywhere(r.rgba, r.covered);
  }
  const auto t2 = std::chrono::steady_clock::now();
  dilate(r.rgba, fill_targets(r.rgba, r.covered, false), options.padding_passes, options.threads);
  const auto t3 = std::chrono::steady_clock::now();
  const auto sec = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
  stats.seconds_raster += sec(t0, t1);
  stats.seconds_fill += sec(t1, t2);
  stats.seconds_pad += sec(t2, t3);
  return std::move(r.rgba);
}

}  // namespace

void fill_and_pad(Image& rgba, const Image& covered, int passes) {
  if (rgba.channels() != 4 || rgba.empty()) {
    throw InputError("fill_and_pad: expected a non-empty RGBA image, got " +
                     std::to_string(rgba.channels()) + " channels");
  }
  if (covered.height() != rgba.height() || covered.width() != rgba.width() ||
      covered.channels() != 1) {
    throw InputError("fill_and_pad: the coverage mask must be " + std::to_string(rgba.height()) +
                     "×" + std::to_string(rgba.width()) + "×1");
  }
  if (passes < 0) throw InputError("fill_and_pad: passes must be ≥ 0");
  dilate(rgba, fill_targets(rgba, covered, true), -1, 0);
  fill_anywhere(rgba, covered);
  dilate(rgba, fill_targets(rgba, covered, false), passes, 0);
}

Image bake_texture(const Mesh& mesh, const SurfaceColorSource& source, const BakeOptions& options,
                   BakeStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  check_options(options, "bake_texture");
  check_mesh(mesh, "bake_texture");
  BakeTarget target;
  target.width = target.height = options.resolution;
  target.faces.resize(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) target.faces[f] = static_cast<int>(f);
  BakeStats s;
  Image out = bake_target(mesh, corner_normals(mesh), target, source, options, s);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats != nullptr) *stats = s;
  return out;
}

Mesh bake_into_input_uvs(const Mesh& mesh, const SurfaceColorSource& source,
                         const BakeOptions& options, BakeStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  check_options(options, "bake_into_input_uvs");
  check_mesh(mesh, "bake_into_input_uvs");
  Mesh out = mesh;
  if (out.materials.empty()) {
    out.materials.emplace_back();
    out.materials.back().name = "baked";
  }
  std::vector<std::vector<int>> faces_of(out.materials.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const int m = mesh.material_of(f);
    if (m < 0 || static_cast<std::size_t>(m) >= out.materials.size()) {
      throw InputError("bake_into_input_uvs: face " + std::to_string(f) + " uses material " +
                       std::to_string(m) + " of " + std::to_string(out.materials.size()));
    }
    faces_of[static_cast<std::size_t>(m)].push_back(static_cast<int>(f));
  }
  const CornerNormals normals = corner_normals(mesh);
  BakeStats s;
  for (std::size_t m = 0; m < out.materials.size(); ++m) {
    if (faces_of[m].empty()) continue;
    Material& material = out.materials[m];
    const Image* old = material.base_color_texture.get();
    if (old != nullptr && old->empty()) old = nullptr;  // an empty texture counts as none
    BakeTarget target;
    target.width = old != nullptr ? old->width() : options.resolution;
    target.height = old != nullptr ? old->height() : options.resolution;
    target.wrap = {true, material.wrap_u, material.wrap_v};
    target.faces = std::move(faces_of[m]);
    const Image baked = bake_target(mesh, normals, target, source, options, s);

    // The renderer shows texel × factor, and the source gives that product: divide the factor
    // out so that the material (kept as it is) shows the baked colour. Colour only: an RGBA
    // texture keeps its own alpha, which is transparency and not what the views saw.
    const int channels = old != nullptr && old->channels() == 4 ? 4 : 3;
    auto texture = std::make_shared<Image>(target.height, target.width, channels, 1.0f);
    for (int y = 0; y < target.height; ++y) {
      for (int x = 0; x < target.width; ++x) {
        const float* b = baked.pixel(y, x);
        float* t = texture->pixel(y, x);
        for (int c = 0; c < 3; ++c) {
          const float k = material.base_color_factor[c];
          t[c] = k > 1e-6f ? std::clamp(b[c] / k, 0.0f, 1.0f) : 0.0f;
        }
        if (channels == 4) t[3] = old->at(y, x, 3);
      }
    }
    if (old == nullptr && material.texture_name.empty()) {
      material.texture_name =
          (material.name.empty() ? std::string("material") : material.name) + "_baked";
    }
    material.base_color_texture = std::move(texture);
  }
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats != nullptr) *stats = s;
  return out;
}

}  // namespace e3d
