// The fills of a bake (texture/bake_detail.hpp): colours for covered texels no view saw, and
// the padding of the gutter.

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

// Colour of texels no seen surface can reach (the source saw nothing at all).

}  // namespace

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
// `none` when there is none.
void fill_anywhere(Image& rgba, const Image& covered, float none) {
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
      if (cov[i] > 0.5f) px[4 * i] = px[4 * i + 1] = px[4 * i + 2] = none, px[4 * i + 3] = 1.0f;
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
      for (int ch = 0; ch < 3; ++ch) px[4 * i + ch] = s >= 0 ? px[4 * s + ch] : none;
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
  // Not core/weld.hpp's weld on purpose: the partition is the same (equal coordinates, −0 = +0),
  // but the BFS below breaks ties between equally near seen faces by adjacency order, which
  // follows these ids (ranks in coordinate order); first-occurrence ids would change which face
  // wins a tie, and so baked texels.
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

}  // namespace e3d::bake_detail
