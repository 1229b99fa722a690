#include "models/patch_prior.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <limits>
#include <random>
#include <string>
#include <utility>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "core/error.hpp"

namespace e3d {

namespace {

using RowMatrixD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Uniform double in [0, 1) from the top 53 bits: the same sequence with every standard library.
double uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);
}

// Element k of the dihedral group D4 applied to z: transpose if bit 2, then flip x if bit 0,
// flip y if bit 1 (the 8 combinations are the 8 flips/rotations).
Latent dihedral(const Latent& z, int k) {
  const bool transpose = (k & 4) != 0;
  const int h = transpose ? z.width() : z.height();
  const int w = transpose ? z.height() : z.width();
  const int c = z.channels();
  Latent out(h, w, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      int sy = transpose ? x : y;
      int sx = transpose ? y : x;
      if ((k & 1) != 0) sx = z.width() - 1 - sx;
      if ((k & 2) != 0) sy = z.height() - 1 - sy;
      std::copy_n(z.pixel(sy, sx), c, out.pixel(y, x));
    }
  }
  return out;
}

// Copies the p×p patch of z at top-left (qy, qx) into dst (p·p·C values, order dy, dx, c).
template <typename T>
void extract_patch(const Latent& z, int qy, int qx, int p, T* dst) {
  const int row = p * z.channels();
  for (int dy = 0; dy < p; ++dy) {
    const float* src = z.pixel(qy + dy, qx);
    for (int k = 0; k < row; ++k) dst[dy * row + k] = static_cast<T>(src[k]);
  }
}

void check_options(const PatchPriorOptions& o) {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw InputError("patch prior: " + what);
  };
  require(o.patch_size >= 1, "patch_size must be ≥ 1");
  require(o.max_patches >= 1, "max_patches must be ≥ 1");
  require(o.stride >= 1, "stride must be ≥ 1");
  require(o.aggregation != PatchAggregation::tent || 2 * o.stride - 1 <= o.patch_size,
          "tent aggregation needs 2·stride − 1 ≤ patch size");
  require(o.pca_dims >= 1 && o.clusters >= 1 && o.probes >= 1 && o.neighbours >= 1 &&
              o.kmeans_iterations >= 0,
          "fast-search options (pca_dims, clusters, probes, neighbours) must be ≥ 1");
}

// Aggregation weight of a patch's pixel k ∈ [0, p) along one axis for positions on a stride-s grid:
// the box of width p − s + 1 convolved with the box of width s, a trapezoid (s = 3, p = 7:
// 1 2 3 3 3 2 1). Its copies shifted by multiples of s sum to the same value at every pixel, so
// every pixel phase of the grid is averaged alike; with equal weights (the plain average) pixels
// are covered by 3, 2, 2 patches per axis in turn at s = 3, p = 7, and the output carries a
// 3-pixel grid pattern of alternating smoothing. Stride 1 (and s > p) gives equal weights: the
// plain average.
std::vector<double> stride_window(int p, int s) {
  std::vector<double> win(static_cast<std::size_t>(p), 1.0);
  if (s <= 1 || s > p) return win;
  for (int k = 0; k < p; ++k) {
    int n = 0;
    for (int j = 0; j < s; ++j) n += (k - j >= 0 && k - j <= p - s) ? 1 : 0;
    win[static_cast<std::size_t>(k)] = static_cast<double>(n);
  }
  return win;
}

// Tent aggregation weight of a patch's pixel k ∈ [0, p) along one axis for positions on a stride-s
// grid: max(0, s − |k − c|) with c = p / 2, a triangle of half-width s on the patch centre
// (s = 3, p = 7: 0 1 2 3 2 1 0). Its copies shifted by multiples of s sum to s at every pixel
// (linear interpolation between the centres of neighbouring grid patches), as long as the
// triangle fits in the patch (2s − 1 ≤ p, checked with the options). The first position of an
// axis (first) keeps the full weight s on its pixels k ≤ c, the last (last) on its pixels k ≥ c,
// so that the border pixels no patch centre reaches read the nearest patch off-centre, as the
// centre aggregation does; the sum is then still s everywhere on a regular grid.
std::vector<double> tent_window(int p, int s, bool first, bool last) {
  std::vector<double> win(static_cast<std::size_t>(p), 0.0);
  const int c = p / 2;
  for (int k = 0; k < p; ++k) {
    double v = std::max(0, s - std::abs(k - c));
    if ((first && k <= c) || (last && k >= c)) v = s;
    win[static_cast<std::size_t>(k)] = v;
  }
  return win;
}

// Positions along one axis for average and tent aggregation: 0, s, 2s, … and always the last,
// n − p.
std::vector<int> grid_positions(int n, int p, int stride) {
  std::vector<int> pos;
  for (int q = 0; q <= n - p; q += stride) pos.push_back(q);
  if (pos.back() != n - p) pos.push_back(n - p);
  return pos;
}

}  // namespace

struct PatchPriorVelocity::Impl {
  int p = 0;
  int c = 0;
  int dim = 0;            // D = p·p·C
  int n = 0;              // patch count
  RowMatrixF patches;     // N×D
  RowMatrixD patches_d;   // N×D, exact mode
  Eigen::VectorXd norms;  // ‖P_i‖², exact mode

  // Fast index.
  Eigen::VectorXf mean;              // D
  RowMatrixF basis;                  // d×D (rows = principal directions)
  RowMatrixF projections;            // N×d, ordered by cluster (see order)
  Eigen::VectorXf projection_norms;  // ‖c_r‖²
  RowMatrixF centroids;              // K×d
  std::vector<int> order;            // projections row r is patch order[r]
  std::vector<int> offsets;          // cluster k holds rows offsets[k] … offsets[k+1]−1

  void build_fast(const PatchPriorOptions& o);
  // Posterior mean patches for the given top-left positions of x_t: out is positions×D.
  void posterior_exact(const Latent& x, const std::vector<std::pair<int, int>>& pos, double sigma,
                       RowMatrixF& out) const;
  void posterior_fast(const Latent& x, const std::vector<std::pair<int, int>>& pos, double sigma,
                      const PatchPriorOptions& o, RowMatrixF& out) const;
};

void PatchPriorVelocity::Impl::build_fast(const PatchPriorOptions& o) {
  const int d = std::min(o.pca_dims, dim);
  // PCA of the patches (double accumulation).
  Eigen::VectorXd mu = patches.cast<double>().colwise().mean().transpose();
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(dim, dim);
  {
    const RowMatrixD centred = patches.cast<double>().rowwise() - mu.transpose();
    cov.noalias() = centred.transpose() * centred;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  // Eigenvalues ascending: take the last d columns, largest first.
  basis.resize(d, dim);
  for (int j = 0; j < d; ++j)
    basis.row(j) = eig.eigenvectors().col(dim - 1 - j).transpose().cast<float>();
  mean = mu.cast<float>();
  const RowMatrixF proj = (patches.rowwise() - mean.transpose()) * basis.transpose();  // N×d

  // k-means (Lloyd) in PCA space, seeded distinct initial centres.
  const int k = std::min(o.clusters, n);
  std::mt19937_64 rng(o.seed ^ 0x9e3779b97f4a7c15ULL);
  std::vector<int> ids(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) ids[static_cast<std::size_t>(i)] = i;
  for (int i = 0; i < k; ++i) {
    const auto j = static_cast<std::size_t>(i) +
                   static_cast<std::size_t>(uniform01(rng) * static_cast<double>(n - i));
    std::swap(ids[static_cast<std::size_t>(i)], ids[std::min(j, static_cast<std::size_t>(n - 1))]);
  }
  RowMatrixF cent(k, d);
  for (int i = 0; i < k; ++i) cent.row(i) = proj.row(ids[static_cast<std::size_t>(i)]);
  std::vector<int> label(static_cast<std::size_t>(n), 0);
  auto assign = [&] {
#pragma omp parallel for schedule(static)
    for (int i = 0; i < n; ++i) {
      float best = std::numeric_limits<float>::max();
      int arg = 0;
      for (int j = 0; j < k; ++j) {
        const float dd = (proj.row(i) - cent.row(j)).squaredNorm();
        if (dd < best) {
          best = dd;
          arg = j;
        }
      }
      label[static_cast<std::size_t>(i)] = arg;
    }
  };
  for (int it = 0; it < o.kmeans_iterations; ++it) {
    assign();
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(k, d);
    std::vector<int> count(static_cast<std::size_t>(k), 0);
    for (int i = 0; i < n; ++i) {
      const int l = label[static_cast<std::size_t>(i)];
      sum.row(l) += proj.row(i).cast<double>();
      ++count[static_cast<std::size_t>(l)];
    }
    for (int j = 0; j < k; ++j) {
      if (count[static_cast<std::size_t>(j)] > 0) {
        cent.row(j) = (sum.row(j) / count[static_cast<std::size_t>(j)]).cast<float>();
      }
    }
  }
  assign();
  centroids = cent;
  offsets.assign(static_cast<std::size_t>(k) + 1, 0);
  for (int i = 0; i < n; ++i)
    ++offsets[static_cast<std::size_t>(label[static_cast<std::size_t>(i)]) + 1];
  for (int j = 0; j < k; ++j)
    offsets[static_cast<std::size_t>(j) + 1] += offsets[static_cast<std::size_t>(j)];
  std::vector<int> fill(offsets.begin(), offsets.end() - 1);
  order.assign(static_cast<std::size_t>(n), 0);
  projections.resize(n, d);
  for (int i = 0; i < n; ++i) {
    const int r = fill[static_cast<std::size_t>(label[static_cast<std::size_t>(i)])]++;
    order[static_cast<std::size_t>(r)] = i;
    projections.row(r) = proj.row(i);
  }
  projection_norms = projections.rowwise().squaredNorm();
}

void PatchPriorVelocity::Impl::posterior_exact(const Latent& x,
                                               const std::vector<std::pair<int, int>>& pos,
                                               double sigma, RowMatrixF& out) const {
  const int count = static_cast<int>(pos.size());
  out.resize(count, dim);
  const double a = 1.0 - sigma;
  const double inv = 1.0 / (2.0 * sigma * sigma);
  constexpr int kBlock = 64;
  const int blocks = (count + kBlock - 1) / kBlock;
#pragma omp parallel for schedule(dynamic)
  for (int b = 0; b < blocks; ++b) {
    const int first = b * kBlock;
    const int rows = std::min(kBlock, count - first);
    RowMatrixD y(rows, dim);
    for (int r = 0; r < rows; ++r) {
      const auto [qy, qx] = pos[static_cast<std::size_t>(first + r)];
      extract_patch(x, qy, qx, p, y.row(r).data());
    }
    // ‖y − aP‖² = ‖y‖² − 2a y·P + a²‖P‖², in double (the terms are O(D), the differences O(σ²)).
    RowMatrixD logits = y * patches_d.transpose();  // rows×N
    for (int r = 0; r < rows; ++r) {
      const double yy = y.row(r).squaredNorm();
      auto l = logits.row(r);
      for (int i = 0; i < n; ++i) l(i) = -(yy - 2.0 * a * l(i) + a * a * norms(i)) * inv;
      const double top = l.maxCoeff();
      double sum = 0.0;
      for (int i = 0; i < n; ++i) sum += (l(i) = std::exp(l(i) - top));
      l /= sum;
    }
    out.middleRows(first, rows) = (logits * patches_d).cast<float>();
  }
}

void PatchPriorVelocity::Impl::posterior_fast(const Latent& x,
                                              const std::vector<std::pair<int, int>>& pos,
                                              double sigma, const PatchPriorOptions& o,
                                              RowMatrixF& out) const {
  const int count = static_cast<int>(pos.size());
  out.resize(count, dim);
  const float a = static_cast<float>(1.0 - sigma);
  const double inv = 1.0 / (2.0 * sigma * sigma);
  const int k = static_cast<int>(centroids.rows());
  const int d = static_cast<int>(basis.rows());
  const int probes = std::min(o.probes, k);
#pragma omp parallel
  {
    Eigen::VectorXf y(dim);
    Eigen::VectorXf q(d);
    std::vector<std::pair<float, int>> cl(static_cast<std::size_t>(k));
    std::vector<std::pair<float, int>> cand;
    std::vector<double> w;
    Eigen::VectorXf dots;
#pragma omp for schedule(dynamic, 64)
    for (int r = 0; r < count; ++r) {
      const auto [qy, qx] = pos[static_cast<std::size_t>(r)];
      extract_patch(x, qy, qx, p, y.data());
      q.noalias() = basis * (y - a * mean);
      const float qq = q.squaredNorm();
      for (int j = 0; j < k; ++j)
        cl[static_cast<std::size_t>(j)] = {(q - a * centroids.row(j).transpose()).squaredNorm(), j};
      // Only the `probes` nearest clusters need ordering; probing continues past them while every
      // probed cluster was empty (k-means can leave a centre without members), and only then is
      // the rest sorted. Pairs order totally (ties by index), so this equals a full sort.
      std::partial_sort(cl.begin(), cl.begin() + probes, cl.end());
      bool sorted_all = probes >= k;
      cand.clear();
      for (int j = 0; j < k && (j < probes || cand.empty()); ++j) {
        if (j == probes && !sorted_all) {
          std::sort(cl.begin() + probes, cl.end());
          sorted_all = true;
        }
        const int c0 = cl[static_cast<std::size_t>(j)].second;
        const int first = offsets[static_cast<std::size_t>(c0)];
        const int members = offsets[static_cast<std::size_t>(c0) + 1] - first;
        if (members == 0) continue;
        // ‖q − a c‖² = ‖q‖² − 2a q·c + a²‖c‖²; the q·c of one cluster is one contiguous GEMV.
        dots.resize(members);
        dots.noalias() = projections.middleRows(first, members) * q;
        for (int r2 = 0; r2 < members; ++r2) {
          cand.emplace_back(qq - 2.0f * a * dots(r2) + a * a * projection_norms(first + r2),
                            first + r2);
        }
      }
      const auto keep = std::min(static_cast<std::size_t>(o.neighbours), cand.size());
      std::nth_element(cand.begin(), cand.begin() + static_cast<std::ptrdiff_t>(keep) - 1,
                       cand.end());
      // Ties broken by index so the kept set does not depend on nth_element's internals.
      std::sort(cand.begin(), cand.begin() + static_cast<std::ptrdiff_t>(keep));
      w.resize(keep);
      double top = -std::numeric_limits<double>::infinity();
      for (std::size_t i = 0; i < keep; ++i) {
        const int id = order[static_cast<std::size_t>(cand[i].second)];
        const double d2 = (y - a * patches.row(id).transpose()).squaredNorm();
        w[i] = -d2 * inv;
        top = std::max(top, w[i]);
      }
      double sum = 0.0;
      for (double& v : w) sum += (v = std::exp(v - top));
      auto m = out.row(r);
      m.setZero();
      for (std::size_t i = 0; i < keep; ++i) {
        const int id = order[static_cast<std::size_t>(cand[i].second)];
        m += static_cast<float>(w[i] / sum) * patches.row(id);
      }
    }
  }
}

PatchPriorVelocity::PatchPriorVelocity(std::span<const Latent> exemplars, PatchPriorOptions options)
    : options_(options), impl_(std::make_unique<Impl>()) {
  check_options(options_);
  if (exemplars.empty()) throw InputError("patch prior: no exemplars given");
  const int p = options_.patch_size;
  const int c = exemplars.front().channels();
  for (const Latent& e : exemplars) {
    if (e.empty() || e.channels() != c) {
      throw InputError("patch prior: exemplars must be non-empty latents with one channel count");
    }
  }
  Impl& m = *impl_;
  m.p = p;
  m.c = c;
  m.dim = p * p * c;

  // Sources: (exemplar, transform), each with its count of valid patch positions.
  const int transforms = options_.flips ? 8 : 1;
  struct Source {
    std::size_t exemplar;
    int transform;
    int h, w;
    std::size_t count;
  };
  std::vector<Source> sources;
  std::size_t total = 0;
  for (std::size_t e = 0; e < exemplars.size(); ++e) {
    for (int t = 0; t < transforms; ++t) {
      const bool tr = (t & 4) != 0;
      const int h = tr ? exemplars[e].width() : exemplars[e].height();
      const int w = tr ? exemplars[e].height() : exemplars[e].width();
      if (h < p || w < p) continue;
      const auto cnt = static_cast<std::size_t>(h - p + 1) * static_cast<std::size_t>(w - p + 1);
      sources.push_back({e, t, h, w, cnt});
      total += cnt;
    }
  }
  if (total == 0) {
    throw InputError("patch prior: every exemplar is smaller than the " + std::to_string(p) + "×" +
                     std::to_string(p) + " patch");
  }
  const auto wanted = std::min(total, static_cast<std::size_t>(options_.max_patches));
  m.n = static_cast<int>(wanted);
  m.patches.resize(m.n, m.dim);
  // Selection sampling (Knuth's algorithm S): a uniform subset, in index order, O(total) time.
  std::mt19937_64 rng(options_.seed);
  std::size_t index = 0;
  std::size_t taken = 0;
  for (const Source& s : sources) {
    const Latent z = dihedral(exemplars[s.exemplar], s.transform);
    const int cols = s.w - p + 1;
    for (std::size_t j = 0; j < s.count; ++j, ++index) {
      const std::size_t need = wanted - taken;
      if (need == 0) break;
      const std::size_t left = total - index;
      if (need < left && uniform01(rng) * static_cast<double>(left) >= static_cast<double>(need)) {
        continue;
      }
      const int qy = static_cast<int>(j / static_cast<std::size_t>(cols));
      const int qx = static_cast<int>(j % static_cast<std::size_t>(cols));
      extract_patch(z, qy, qx, p, m.patches.row(static_cast<Eigen::Index>(taken)).data());
      ++taken;
    }
  }
  m.n = static_cast<int>(taken);
  m.patches.conservativeResize(m.n, m.dim);

  if (options_.search == PatchSearch::exact) {
    m.patches_d = m.patches.cast<double>();
    m.norms = m.patches_d.rowwise().squaredNorm();
  } else {
    m.build_fast(options_);
  }
}

PatchPriorVelocity::~PatchPriorVelocity() = default;

int PatchPriorVelocity::patch_count() const { return impl_->n; }
int PatchPriorVelocity::channels() const { return impl_->c; }

Latent PatchPriorVelocity::x0_estimate(const Latent& x_t, double sigma, int first_column) const {
  const Impl& m = *impl_;
  const int p = m.p;
  if (x_t.channels() != m.c) {
    throw InputError("patch prior: latent has " + std::to_string(x_t.channels()) +
                     " channels, the exemplars " + std::to_string(m.c));
  }
  if (x_t.height() < p || x_t.width() < p) {
    throw InputError("patch prior: latent " + std::to_string(x_t.width()) + "×" +
                     std::to_string(x_t.height()) + " is smaller than the patch size " +
                     std::to_string(p));
  }
  if (!(sigma > 0.0 && sigma <= 1.0)) throw InputError("patch prior: σ must be in (0, 1]");
  if (first_column < 0 || first_column >= x_t.width()) {
    throw InputError("patch prior: first column " + std::to_string(first_column) +
                     " outside the latent's " + std::to_string(x_t.width()));
  }

  const int h = x_t.height();
  const int w = x_t.width();
  const int c = m.c;
  auto posterior = [&](const std::vector<std::pair<int, int>>& pos, RowMatrixF& out) {
    if (options_.search == PatchSearch::exact) {
      m.posterior_exact(x_t, pos, sigma, out);
    } else {
      m.posterior_fast(x_t, pos, sigma, options_, out);
    }
  };

  // Columns before first_column keep x_t (overwritten below where computed).
  Latent x0 = x_t;
  RowMatrixF means;
  std::vector<std::pair<int, int>> pos;
  if (options_.aggregation == PatchAggregation::centre) {
    // One position per pixel: centred, clamped to the valid range. Rows in chunks to bound memory.
    const int half = p / 2;
    constexpr int kChunkRows = 8;
    for (int y0 = 0; y0 < h; y0 += kChunkRows) {
      const int y1 = std::min(h, y0 + kChunkRows);
      pos.clear();
      for (int y = y0; y < y1; ++y) {
        for (int x = first_column; x < w; ++x) {
          pos.emplace_back(std::clamp(y - half, 0, h - p), std::clamp(x - half, 0, w - p));
        }
      }
      posterior(pos, means);
      std::size_t r = 0;
      for (int y = y0; y < y1; ++y) {
        for (int x = first_column; x < w; ++x, ++r) {
          const auto [qy, qx] = pos[r];
          const float* src =
              means.row(static_cast<Eigen::Index>(r)).data() + ((y - qy) * p + (x - qx)) * c;
          std::copy_n(src, c, x0.pixel(y, x));
        }
      }
    }
    return x0;
  }

  // Weighted mean (average or tent weights) over every grid position covering the pixel.
  // Posterior means are computed
  // in parallel per chunk of position rows, then added serially, so the sum order is fixed.
  const std::vector<int> ys = grid_positions(h, p, options_.stride);
  const std::vector<int> xs_all = grid_positions(w, p, options_.stride);
  // Per-axis weights of each grid position (the tent's first and last positions differ).
  const auto axis_windows = [&](const std::vector<int>& qs) {
    std::vector<std::vector<double>> out;
    for (std::size_t i = 0; i < qs.size(); ++i) {
      out.push_back(options_.aggregation == PatchAggregation::tent
                        ? tent_window(p, options_.stride, i == 0, i + 1 == qs.size())
                        : stride_window(p, options_.stride));
    }
    return out;
  };
  const std::vector<std::vector<double>> wins_y = axis_windows(ys);
  const std::vector<std::vector<double>> wins_x_all = axis_windows(xs_all);
  // The positions (and their windows) whose patch covers a column from first_column on.
  std::vector<int> xs;
  std::vector<std::vector<double>> wins_x;
  for (std::size_t i = 0; i < xs_all.size(); ++i) {
    if (xs_all[i] + p <= first_column) continue;
    xs.push_back(xs_all[i]);
    wins_x.push_back(wins_x_all[i]);
  }
  std::vector<double> acc(x0.size(), 0.0);
  std::vector<double> hits(static_cast<std::size_t>(h) * static_cast<std::size_t>(w), 0.0);
  constexpr std::size_t kChunkRows = 8;
  const int row = p * c;
  for (std::size_t i0 = 0; i0 < ys.size(); i0 += kChunkRows) {
    const std::size_t i1 = std::min(ys.size(), i0 + kChunkRows);
    pos.clear();
    for (std::size_t i = i0; i < i1; ++i) {
      for (int qx : xs) pos.emplace_back(ys[i], qx);
    }
    posterior(pos, means);
    for (std::size_t r = 0; r < pos.size(); ++r) {
      const auto [qy, qx] = pos[r];
      const std::vector<double>& win_y = wins_y[i0 + r / xs.size()];
      const std::vector<double>& win_x = wins_x[r % xs.size()];
      const float* mp = means.row(static_cast<Eigen::Index>(r)).data();
      for (int dy = 0; dy < p; ++dy) {
        double* dst =
            acc.data() + (static_cast<std::size_t>(qy + dy) * static_cast<std::size_t>(w) +
                          static_cast<std::size_t>(qx)) *
                             static_cast<std::size_t>(c);
        const float* src = mp + dy * row;
        const double wy = win_y[static_cast<std::size_t>(dy)];
        double* hit = hits.data() +
                      static_cast<std::size_t>(qy + dy) * static_cast<std::size_t>(w) +
                      static_cast<std::size_t>(qx);
        for (int dx = 0; dx < p; ++dx) {
          const double wgt = wy * win_x[static_cast<std::size_t>(dx)];
          if (wgt == 0.0) continue;
          for (int k = 0; k < c; ++k) dst[dx * c + k] += wgt * src[dx * c + k];
          hit[dx] += wgt;
        }
      }
    }
  }
  auto out = x0.data();
  for (std::size_t i = 0; i < hits.size(); ++i) {
    if (static_cast<int>(i % static_cast<std::size_t>(w)) < first_column) continue;
    const double inv = 1.0 / hits[i];
    for (int k = 0; k < c; ++k) {
      const std::size_t j = i * static_cast<std::size_t>(c) + static_cast<std::size_t>(k);
      out[j] = static_cast<float>(acc[j] * inv);
    }
  }
  return x0;
}

Latent PatchPriorVelocity::velocity(const Latent& x_t, double sigma,
                                    const Conditioning& conditioning) const {
  // On the two-view grid the sampler replaces the reference half's velocity: the current half
  // alone (x̂0 = x_t, v = 0, before it).
  const int first = conditioning.layout.columns == 2 ? x_t.width() / 2 : 0;
  const Latent x0 = x0_estimate(x_t, sigma, first);
  Latent v(x_t.height(), x_t.width(), x_t.channels());
  auto vd = v.data();
  auto xd = x_t.data();
  auto x0d = x0.data();
  const double inv = 1.0 / sigma;
  for (std::size_t i = 0; i < vd.size(); ++i) {
    vd[i] = static_cast<float>((static_cast<double>(xd[i]) - static_cast<double>(x0d[i])) * inv);
  }
  return v;
}

std::span<const int> default_self_exemplar_factors() {
  static constexpr std::array<int, 3> kFactors = {2, 4, 8};
  return kFactors;
}

std::vector<Latent> self_exemplars(const Latent& z, std::span<const int> factors, int min_size) {
  std::vector<Latent> out;
  const int c = z.channels();
  for (int f : factors) {
    if (f < 1) throw InputError("self-exemplars: downscale factor must be ≥ 1");
    const int h = z.height() / f;
    const int w = z.width() / f;
    if (h < std::max(1, min_size) || w < std::max(1, min_size)) continue;
    Latent s(h, w, c);
    const double inv = 1.0 / (static_cast<double>(f) * f);
    std::vector<double> sum(static_cast<std::size_t>(c));
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        std::fill(sum.begin(), sum.end(), 0.0);
        for (int dy = 0; dy < f; ++dy) {
          for (int dx = 0; dx < f; ++dx) {
            const float* px = z.pixel(y * f + dy, x * f + dx);
            for (int k = 0; k < c; ++k) sum[static_cast<std::size_t>(k)] += px[k];
          }
        }
        for (int k = 0; k < c; ++k)
          s.at(y, x, k) = static_cast<float>(sum[static_cast<std::size_t>(k)] * inv);
      }
    }
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace e3d
