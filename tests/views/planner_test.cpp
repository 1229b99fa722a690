#include "views/planner.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <vector>

#include "core/error.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

constexpr double kDeg = std::numbers::pi / 180.0;

Eigen::Vector3d direction_of(const ViewAngles& v) {
  Camera c;
  c.yaw_deg = v.yaw_deg;
  c.pitch_deg = v.pitch_deg;
  return camera_position(c).normalized();
}

// An H×W×1 map filled with `value`.
Image filled(int h, int w, float value) { return Image(h, w, 1, value); }

int count_set(const Image& mask) {
  int n = 0;
  for (float v : mask.data()) n += v > 0.5f ? 1 : 0;
  return n;
}

// Reference morphology by brute force (square windows, the image edge neutral), to cross-check
// refinement_mask's OpenCV calls.
std::vector<int> naive_filter(const std::vector<int>& a, int h, int w, int size, bool dilate) {
  const int r = size / 2;
  std::vector<int> out(a.size());
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      int v = dilate ? 0 : 1;
      for (int dy = -r; dy <= r; ++dy) {
        for (int dx = -r; dx <= r; ++dx) {
          const int yy = y + dy;
          const int xx = x + dx;
          if (yy < 0 || xx < 0 || yy >= h || xx >= w) continue;
          const int s = a[static_cast<std::size_t>(yy * w + xx)];
          v = dilate ? std::max(v, s) : std::min(v, s);
        }
      }
      out[static_cast<std::size_t>(y * w + x)] = v;
    }
  }
  return out;
}

Mesh append(const Mesh& a, const Mesh& b, const Eigen::Vector3f& shift) {
  Mesh m;
  m.positions = a.positions;
  m.faces = a.faces;
  const int offset = static_cast<int>(a.positions.size());
  for (const auto& p : b.positions) m.positions.push_back(p + shift);
  for (const auto& f : b.faces) m.faces.push_back(f + Eigen::Vector3i::Constant(offset));
  return m;
}

// A quad facing +Z, positions and faces only (smooth normals from the renderer: +Z).
Mesh bare_quad(float half) {
  const Mesh q = make_quad(half);
  Mesh m;
  m.positions = q.positions;
  m.faces = q.faces;
  return m;
}

// The camera at +Z, looking at the front of make_quad: yaw 180 (core/camera.hpp).
constexpr double kQuadFront = 180.0;

// Loaded once: decoding its texture is a good part of a test's time.
const Mesh& load_spot() {
  static const Mesh spot = [] {
    Mesh m = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
    normalize_mesh(m);
    return m;
  }();
  return spot;
}

struct LoopRecord {
  PlannedView planned;
  RefineType assessed = RefineType::kSkip;
  bool refined = false;
};

// What the loop does with the planner, without refining anything: assess each proposed view at
// `resolution`, mark it refined unless it is skipped.
std::vector<LoopRecord> run_loop(ViewPlanner& planner, int resolution, int max_views = 200) {
  std::vector<LoopRecord> records;
  while (auto view = planner.next_view()) {
    LoopRecord r;
    r.planned = *view;
    const Camera camera = planner.camera_for(view->angles, resolution, resolution);
    const ViewAssessment a = planner.assess(view->angles, resolution, resolution);
    r.assessed = a.type;
    if (a.type != RefineType::kSkip) {
      planner.mark_refined(camera);
      r.refined = true;
    }
    records.push_back(r);
    if (static_cast<int>(records.size()) >= max_views) break;
  }
  return records;
}

// Coverage of a cube of edge `size` by refined cameras, from area-weighted surface samples (an
// n×n grid of cell centres on each face). The cube is convex, so a point is visible from a view
// exactly when its face faces it: this does not use the planner's depth test.
double cube_coverage(const std::vector<Camera>& cameras, double tau, int n = 24) {
  int covered = 0;
  int total = 0;
  for (int axis = 0; axis < 3; ++axis) {
    for (double sign : {-1.0, 1.0}) {
      Eigen::Vector3d normal = Eigen::Vector3d::Zero();
      normal[axis] = sign;
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          double best = 0.0;
          for (const Camera& c : cameras) {
            best = std::max(best, normal.dot(-view_direction(c)));
          }
          covered += best >= tau ? 1 : 0;
          ++total;
        }
      }
    }
  }
  return static_cast<double>(covered) / total;
}

// The same coverage through the planner's own seen-cosine maps (its depth test, not convexity):
// the share of the foreground with seen cosine ≥ tau over the six axis views, each of which sees
// one face of the cube frontally.
double seen_share_from_axes(const ViewPlanner& planner, const Mesh& cube, double tau) {
  const MeshRenderer renderer(cube);
  long long seen = 0;
  long long fg = 0;
  for (const ViewAngles& v : view_preset("cube")) {
    const ViewAssessment a = planner.assess(v, 96, 96);
    const GBuffer g = renderer.render(a.camera);
    for (int y = 0; y < 96; ++y) {
      for (int x = 0; x < 96; ++x) {
        if (g.foreground.at(y, x) < 0.5f) continue;
        ++fg;
        seen += a.seen_cosine.at(y, x) >= tau ? 1 : 0;
      }
    }
  }
  return static_cast<double>(seen) / static_cast<double>(fg);
}

PlannerOptions small_options(int scoring = 96, int visibility = 192) {
  PlannerOptions o;
  o.scoring_resolution = scoring;
  o.visibility_resolution = visibility;
  return o;
}

// --- refine_type and view_score -----------------------------------------------------------------

TEST(RefineType, ThresholdsAtTheirBoundaries) {
  EXPECT_EQ(refine_type(1.0), RefineType::kSignificant);
  EXPECT_EQ(refine_type(0.5), RefineType::kSignificant);  // r ≥ 0.5
  EXPECT_EQ(refine_type(std::nextafter(0.5, 0.0)), RefineType::kMinor);
  EXPECT_EQ(refine_type(std::nextafter(0.1, 1.0)), RefineType::kMinor);
  EXPECT_EQ(refine_type(0.1), RefineType::kNegligible);  // r > 0.1 only
  EXPECT_EQ(refine_type(std::nextafter(0.02, 1.0)), RefineType::kNegligible);
  EXPECT_EQ(refine_type(0.02), RefineType::kSkip);  // r > 0.02 only
  EXPECT_EQ(refine_type(0.0), RefineType::kSkip);
  EXPECT_EQ(refine_type(std::numeric_limits<double>::quiet_NaN()), RefineType::kSkip);
  const RefineThresholds custom{.significant = 0.8, .minor = 0.4, .negligible = 0.2};
  EXPECT_EQ(refine_type(0.6, custom), RefineType::kMinor);
  EXPECT_EQ(refine_type(0.2, custom), RefineType::kSkip);

  EXPECT_STREQ(to_string(RefineType::kSignificant), "significant");
  EXPECT_STREQ(to_string(RefineType::kMinor), "minor");
  EXPECT_STREQ(to_string(RefineType::kNegligible), "negligible");
  EXPECT_STREQ(to_string(RefineType::kSkip), "skip");

  EXPECT_THROW(refine_type(0.3, {.significant = 0.1, .minor = 0.5, .negligible = 0.02}),
               InputError);
  EXPECT_THROW(refine_type(0.3, {.significant = 1.5}), InputError);
  EXPECT_THROW(refine_type(0.3, {.negligible = -0.1}), InputError);
}

TEST(ViewScore, RatioOfCosineWeightedMaskToForeground) {
  // 10×10 view, foreground the left 8 columns, mask the top 5 rows, cosine 0.8 on the mask and 0.3
  // elsewhere: r = (5·8·0.8) / (10·8) = 0.4.
  Image fg = filled(10, 10, 0.0f);
  Image mask = filled(10, 10, 0.0f);
  Image cosine = filled(10, 10, 0.3f);
  for (int y = 0; y < 10; ++y) {
    for (int x = 0; x < 8; ++x) {
      fg.at(y, x) = 1.0f;
      if (y < 5) {
        mask.at(y, x) = 1.0f;
        cosine.at(y, x) = 0.8f;
      }
    }
  }
  EXPECT_NEAR(view_score(mask, cosine, fg), 0.4, 1e-7);
  // A full mask seen frontally scores the foreground's share: 1.
  EXPECT_NEAR(view_score(fg, filled(10, 10, 1.0f), fg), 1.0, 1e-12);
  EXPECT_EQ(view_score(filled(4, 4, 0.0f), filled(4, 4, 1.0f), filled(4, 4, 0.0f)), 0.0);
  EXPECT_THROW(view_score(mask, filled(10, 9, 1.0f), fg), InputError);
  EXPECT_THROW(view_score(Image(10, 10, 3), cosine, fg), InputError);
  EXPECT_THROW(view_score(Image(), cosine, fg), InputError);
}

// --- refinement_mask -----------------------------------------------------------------------------

TEST(RefinementMask, OneUnrefinedPixelGrowsToTheDilationSquare) {
  Image seen = filled(20, 20, 1.0f);
  seen.at(10, 10) = 0.2f;
  const Image mask = refinement_mask(seen, filled(20, 20, 1.0f));
  EXPECT_EQ(count_set(mask), 25);
  for (int y = 0; y < 20; ++y) {
    for (int x = 0; x < 20; ++x) {
      const bool inside = std::abs(y - 10) <= 2 && std::abs(x - 10) <= 2;
      EXPECT_EQ(mask.at(y, x), inside ? 1.0f : 0.0f) << y << "," << x;
    }
  }
  // tau is a strict bound: a seen cosine of exactly tau is refined.
  seen.at(10, 10) = 0.5f;
  EXPECT_EQ(count_set(refinement_mask(seen, filled(20, 20, 1.0f))), 0);
  // Kernel sizes 1: the mask is the thresholded map itself.
  seen.at(10, 10) = 0.0f;
  EXPECT_EQ(count_set(refinement_mask(seen, filled(20, 20, 1.0f),
                                      {.tau = 0.5, .close_size = 1, .dilate_size = 1})),
            1);
}

TEST(RefinementMask, BackgroundNeitherSeedsNorReceivesTheMask) {
  // A fully refined foreground square on a background whose seen cosine is 0: nothing to refine.
  Image fg = filled(20, 20, 0.0f);
  Image seen = filled(20, 20, 0.0f);
  for (int y = 5; y < 15; ++y) {
    for (int x = 5; x < 15; ++x) {
      fg.at(y, x) = 1.0f;
      seen.at(y, x) = 0.9f;
    }
  }
  EXPECT_EQ(count_set(refinement_mask(seen, fg)), 0);
  // An unrefined pixel at the foreground's corner: its 5×5 square clipped to the foreground, 3×3.
  seen.at(5, 5) = 0.1f;
  const Image mask = refinement_mask(seen, fg);
  EXPECT_EQ(count_set(mask), 9);
  EXPECT_EQ(mask.at(7, 7), 1.0f);
  EXPECT_EQ(mask.at(4, 4), 0.0f);
}

TEST(RefinementMask, ImageBorderIsNeutral) {
  // The left column unrefined: a close that padded with 0 would erode it away.
  Image seen = filled(12, 12, 1.0f);
  for (int y = 0; y < 12; ++y) seen.at(y, 0) = 0.0f;
  const Image closed =
      refinement_mask(seen, filled(12, 12, 1.0f), {.tau = 0.5, .close_size = 5, .dilate_size = 1});
  EXPECT_EQ(count_set(closed), 12);
  for (int y = 0; y < 12; ++y) EXPECT_EQ(closed.at(y, 0), 1.0f);
  // The corner pixel dilates to a 3×3 corner square, not past the edge.
  Image corner = filled(12, 12, 1.0f);
  corner.at(0, 0) = 0.0f;
  EXPECT_EQ(count_set(refinement_mask(corner, filled(12, 12, 1.0f))), 9);
}

TEST(RefinementMask, CloseFillsGapsTheDilationAloneLeaves) {
  // Two unrefined pixels 6 apart on a row. A 5×5 dilation alone leaves column 8 between their
  // squares (2 × 25 pixels); a 7×7 close first joins them along the row, so the dilation covers
  // rows 8..12 × columns 3..13 (55 pixels).
  Image seen = filled(21, 21, 1.0f);
  seen.at(10, 5) = 0.0f;
  seen.at(10, 11) = 0.0f;
  const Image fg = filled(21, 21, 1.0f);
  EXPECT_EQ(count_set(refinement_mask(seen, fg, {.tau = 0.5, .close_size = 1, .dilate_size = 5})),
            50);
  const Image closed = refinement_mask(seen, fg, {.tau = 0.5, .close_size = 7, .dilate_size = 5});
  EXPECT_EQ(count_set(closed), 55);
  EXPECT_EQ(closed.at(10, 8), 1.0f);
  EXPECT_EQ(closed.at(7, 8), 0.0f);
}

TEST(RefinementMask, MatchesBruteForceMorphologyOnARandomMap) {
  const int h = 37;
  const int w = 29;
  std::mt19937 rng(5);
  Image seen(h, w, 1);
  Image fg(h, w, 1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      seen.at(y, x) = static_cast<float>(rng() % 1000) / 1000.0f;
      // An irregular foreground: an ellipse with holes.
      const double u = (x - 14.0) / 13.0;
      const double v = (y - 18.0) / 17.0;
      fg.at(y, x) = u * u + v * v < 1.0 && rng() % 9 != 0 ? 1.0f : 0.0f;
    }
  }
  for (const MaskOptions& o : {MaskOptions{.tau = 0.15, .close_size = 5, .dilate_size = 5},
                               MaskOptions{.tau = 0.08, .close_size = 7, .dilate_size = 3},
                               MaskOptions{.tau = 0.1, .close_size = 3, .dilate_size = 1}}) {
    std::vector<int> a(static_cast<std::size_t>(h * w));
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        a[static_cast<std::size_t>(y * w + x)] = fg.at(y, x) > 0.5f && seen.at(y, x) < o.tau;
      }
    }
    auto b = naive_filter(naive_filter(a, h, w, o.close_size, true), h, w, o.close_size, false);
    b = naive_filter(b, h, w, o.dilate_size, true);
    const Image mask = refinement_mask(seen, fg, o);
    int mismatches = 0;
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const bool expected = b[static_cast<std::size_t>(y * w + x)] != 0 && fg.at(y, x) > 0.5f;
        mismatches += (mask.at(y, x) > 0.5f) != expected ? 1 : 0;
      }
    }
    EXPECT_EQ(mismatches, 0) << "tau " << o.tau << " close " << o.close_size;
    EXPECT_GT(count_set(mask), 0);
  }
}

TEST(RefinementMask, EqualSquaresMakeTheCloseRedundantAwayFromTheBorder) {
  // A dilation by a square is already closed under that square (dilate(close(A)) = dilate(A)), so
  // with the default 5/5 sizes the close of DESIGN.md changes nothing except next to the image
  // border (where OpenCV's neutral border lets the close grow). Kept because DESIGN.md asks for it
  // and it matters when close_size > dilate_size.
  const int n = 40;
  std::mt19937 rng(11);
  Image seen(n, n, 1, 1.0f);
  for (int y = 4; y < n - 4; ++y) {
    for (int x = 4; x < n - 4; ++x) seen.at(y, x) = rng() % 5 == 0 ? 0.0f : 1.0f;
  }
  const Image fg = filled(n, n, 1.0f);
  const Image both = refinement_mask(seen, fg);
  const Image dilate_only = refinement_mask(seen, fg, {.tau = 0.5, .close_size = 1});
  EXPECT_EQ(both, dilate_only);
  EXPECT_GT(count_set(both), 300);
}

TEST(RefinementMask, RejectsBadInput) {
  const Image seen = filled(8, 8, 0.0f);
  EXPECT_THROW(refinement_mask(seen, filled(8, 7, 1.0f)), InputError);
  EXPECT_THROW(refinement_mask(Image(8, 8, 3), filled(8, 8, 1.0f)), InputError);
  EXPECT_THROW(refinement_mask(Image(), Image()), InputError);
  EXPECT_THROW(refinement_mask(seen, filled(8, 8, 1.0f), {.tau = 0.5, .close_size = 4}),
               InputError);
  EXPECT_THROW(refinement_mask(seen, filled(8, 8, 1.0f), {.tau = 0.5, .dilate_size = 0}),
               InputError);
  EXPECT_THROW(refinement_mask(seen, filled(8, 8, 1.0f), {.tau = 0.0}), InputError);
}

// --- seen_cosine ---------------------------------------------------------------------------------

class SeenCosineOnQuads : public ::testing::Test {
 protected:
  // The seen-cosine map of the quad's front view (yaw 180) at 96² after `refined`.
  Image seen_from_front(const std::vector<RefinedView>& refined, GBuffer* out = nullptr) const {
    const GBuffer g = renderer_.render(fit_camera(quad_, kQuadFront, 0.0, 96, 96));
    if (out != nullptr) *out = g;
    return seen_cosine(g, refined);
  }
  static RefinedView refined_at(const Mesh& mesh, const MeshRenderer& renderer, double yaw,
                                double pitch, int resolution) {
    const Camera c = fit_camera(mesh, yaw, pitch, resolution, resolution);
    return {c, renderer.render(c).depth};
  }
  RefinedView refined_at(double yaw, double pitch, int resolution) const {
    return refined_at(quad_, renderer_, yaw, pitch, resolution);
  }

  const Mesh quad_ = bare_quad(0.5f);
  const MeshRenderer renderer_{quad_};
};

TEST_F(SeenCosineOnQuads, IsTheBestCosineAboveTheMinimumOnly) {
  EXPECT_EQ(count_set(seen_from_front({})), 0);  // nothing refined: all 0
  GBuffer g;
  for (double angle : {0.0, 40.0, 55.0, 70.0, 75.0}) {
    // A single refined view turned by `angle` about +Y: n · d_j = cos(angle) on the whole quad,
    // counted only where it is ≥ 0.3 (cos 70° = 0.342, cos 75° = 0.259).
    const Image seen = seen_from_front({refined_at(kQuadFront + angle, 0.0, 128)}, &g);
    const double expected = std::cos(angle * kDeg) >= 0.3 ? std::cos(angle * kDeg) : 0.0;
    int fg = 0;
    int matching = 0;
    for (int y = 0; y < 96; ++y) {
      for (int x = 0; x < 96; ++x) {
        if (g.foreground.at(y, x) < 0.5f) {
          EXPECT_EQ(seen.at(y, x), 0.0f);
          continue;
        }
        ++fg;
        matching += std::abs(seen.at(y, x) - expected) < 1e-4 ? 1 : 0;
      }
    }
    // All of it (7396 of 7396 pixels here), but for a pixel or two of slack at the outline.
    EXPECT_GE(matching, fg - 10) << "angle " << angle;
  }
  // The best of several views.
  const Image seen = seen_from_front({refined_at(kQuadFront + 60.0, 0.0, 128),
                                      refined_at(kQuadFront - 20.0, 10.0, 128),
                                      refined_at(kQuadFront + 10.0, 80.0, 128)});
  EXPECT_NEAR(seen.at(48, 48), std::cos(20 * kDeg) * std::cos(10 * kDeg), 1e-4);
  // Seen from behind (yaw 0): the back side, cos −1, never counts.
  EXPECT_EQ(count_set(seen_from_front({refined_at(0.0, 0.0, 128)})), 0);
}

TEST_F(SeenCosineOnQuads, SlantedSurfacePassesTheDepthTestOfACoarseDepthMap) {
  // Seen at 70° through a 64² depth map, the quad's depth changes by ~0.05 per depth-map pixel,
  // fifty times the tolerance: comparing with the nearest pixel's depth would fail wherever that
  // sample lies on the near side of the point, about half the quad.
  GBuffer g;
  const Image seen = seen_from_front({refined_at(kQuadFront + 70.0, 0.0, 64)}, &g);
  int fg = 0;
  int seen_ok = 0;
  for (int y = 0; y < 96; ++y) {
    for (int x = 0; x < 96; ++x) {
      if (g.foreground.at(y, x) < 0.5f) continue;
      ++fg;
      seen_ok += std::abs(seen.at(y, x) - std::cos(70 * kDeg)) < 1e-4 ? 1 : 0;
    }
  }
  EXPECT_GE(seen_ok, fg - 10);
}

TEST_F(SeenCosineOnQuads, OccludedSurfaceIsNotSeen) {
  // A small quad (half 0.2) 0.3 in front of a large one (half 0.5), both facing +Z. Refined from
  // +Z, the large quad's centre is hidden behind the small one: seen from an oblique view, the
  // large quad's points with |x|, |y| < 0.2 have seen cosine 0, all others 1 (n · d_j = 1).
  const Mesh mesh = append(bare_quad(0.5f), bare_quad(0.2f), {0.0f, 0.0f, 0.3f});
  const MeshRenderer renderer(mesh);
  const RefinedView front = refined_at(mesh, renderer, kQuadFront, 0.0, 128);
  const GBuffer g = renderer.render(fit_camera(mesh, kQuadFront + 40.0, -15.0, 128, 128));
  const Image seen = seen_cosine(g, std::vector<RefinedView>{front});
  // Depth-map pixels near the occluder's outline may go either way.
  const double band = 1.5 * pixel_size(front.camera);
  int hidden = 0;
  int checked = 0;
  int wrong = 0;
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      if (g.foreground.at(y, x) < 0.5f) continue;
      const float* p = g.position.pixel(y, x);
      const bool on_large = g.face_at(y, x) < 2;
      const double reach = std::max(std::abs(p[0]), std::abs(p[1]));
      if (on_large && std::abs(reach - 0.2) < band) continue;
      const bool occluded = on_large && reach < 0.2;
      hidden += occluded ? 1 : 0;
      ++checked;
      wrong += std::abs(seen.at(y, x) - (occluded ? 0.0f : 1.0f)) > 1e-4 ? 1 : 0;
    }
  }
  EXPECT_GT(hidden, 200);  // the oblique view does see part of the hidden region
  EXPECT_GT(checked, 5000);
  EXPECT_EQ(wrong, 0);
}

TEST_F(SeenCosineOnQuads, RejectsMismatchedInput) {
  GBuffer g = renderer_.render(fit_camera(quad_, kQuadFront, 0.0, 16, 16));
  RefinedView bad = refined_at(kQuadFront, 0.0, 16);
  bad.camera.width = 17;
  EXPECT_THROW(seen_cosine(g, std::vector<RefinedView>{bad}), InputError);
  bad = refined_at(kQuadFront, 0.0, 16);
  bad.depth.at(3, 3) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(seen_cosine(g, std::vector<RefinedView>{bad}), InputError);
  EXPECT_THROW(seen_cosine(g, {}, {.min_cosine = 1.5}), InputError);
  EXPECT_THROW(seen_cosine(g, {}, {.min_cosine = 0.3, .depth_tolerance = -1.0}), InputError);
  g.normal = Image(16, 15, 3);
  EXPECT_THROW(seen_cosine(g, {}), InputError);
}

// --- candidate pool ------------------------------------------------------------------------------

TEST(CandidatePool, ReproducibleForASeed) {
  const auto a = candidate_pool(42, 100);
  EXPECT_EQ(a.size(), 100u);
  EXPECT_EQ(a, candidate_pool(42, 100));
  EXPECT_NE(a, candidate_pool(43, 100));
  // A longer pool starts with the shorter one.
  const auto longer = candidate_pool(42, 150);
  EXPECT_TRUE(std::equal(a.begin(), a.end(), longer.begin()));
  for (const auto& v : a) {
    EXPECT_GE(v.yaw_deg, 0.0);
    EXPECT_LT(v.yaw_deg, 360.0);
    EXPECT_LE(std::abs(v.pitch_deg), 90.0);
  }
  const Mesh cube = make_cube();
  PlannerOptions o = small_options();
  o.seed = 42;
  const ViewPlanner planner(cube, o);
  EXPECT_EQ(planner.candidates(), a);
  EXPECT_THROW(candidate_pool(1, 0), InputError);
  EXPECT_THROW(candidate_pool(1, -5), InputError);
}

TEST(CandidatePool, UniformOnTheSphere) {
  // With N directions uniform on the sphere each coordinate has mean 0 and variance 1/3, so each
  // component of the mean vector has σ = 1/√(3N) ≈ 0.0041; the up coordinate (world +Y, which is
  // sin(pitch)) and the azimuth are uniform, checked by the Kolmogorov–Smirnov distance
  // (1.63/√N ≈ 0.0115 is its 1% critical value).
  const int n = 20000;
  const auto pool = candidate_pool(7, n);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  std::vector<double> up;
  std::vector<double> side;   // x
  std::vector<double> depth;  // z: on a uniform sphere every coordinate is U[−1, 1] (Archimedes)
  std::vector<double> azimuth;
  for (const auto& v : pool) {
    const Eigen::Vector3d d = direction_of(v);
    mean += d / n;
    up.push_back(d.y());
    side.push_back(d.x());
    depth.push_back(d.z());
    azimuth.push_back(std::atan2(-d.x(), -d.z()));  // = yaw, in (−π, π]
  }
  EXPECT_LT(mean.norm(), 0.02);
  auto ks = [](std::vector<double> x, double lo, double hi) {
    std::sort(x.begin(), x.end());
    double d = 0.0;
    const double m = static_cast<double>(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) {
      const double f = (x[i] - lo) / (hi - lo);
      d = std::max({d, std::abs(f - i / m), std::abs(f - (i + 1) / m)});
    }
    return d;
  };
  EXPECT_LT(ks(up, -1.0, 1.0), 1.63 / std::sqrt(n));
  EXPECT_LT(ks(side, -1.0, 1.0), 1.63 / std::sqrt(n));
  EXPECT_LT(ks(depth, -1.0, 1.0), 1.63 / std::sqrt(n));
  EXPECT_LT(ks(azimuth, -std::numbers::pi, std::numbers::pi), 1.63 / std::sqrt(n));
  // Not uniform in pitch: an equal-angle pool would put a third of its views above 30°, the sphere
  // puts a quarter (1 − sin 30°) / 2 there.
  const auto above = std::count_if(up.begin(), up.end(), [](double y) { return y > 0.5; });
  EXPECT_NEAR(static_cast<double>(above) / n, 0.25, 0.015);
}

// --- the planner ---------------------------------------------------------------------------------

// The test: on a cube, the 12 main views plus the greedy choices cover every face, and no
// skipped view is refined.
TEST(ViewPlanner, MainScheduleOnACubeHasTheAnalyticScores) {
  const Mesh cube = make_cube();
  PlannerOptions o = small_options(128, 256);
  ViewPlanner planner(cube, o);
  const auto records = run_loop(planner, 160);
  ASSERT_GE(records.size(), 12u);
  for (std::size_t i = 0; i < 12; ++i) {
    EXPECT_EQ(records[i].planned.source, PlannedView::Source::kMainSchedule);
    EXPECT_EQ(records[i].planned.index, static_cast<int>(i));
    EXPECT_EQ(records[i].planned.angles, main_schedule()[i]);
  }
  // The four horizontal views each see a new face frontally: r = 1.
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_NEAR(records[i].planned.score, 1.0, 0.01) << i;
    EXPECT_EQ(records[i].assessed, RefineType::kSignificant);
  }
  // (0, 45) sees the unseen top face and the seen front face, each with projected area cos 45°
  // (foreground 1 × √2): the top gives r = cos 45° · ½ = 0.354, and the dilation spreads the mask
  // 2 pixels (2 s world units, s the pixel size) into the front face, adding
  // cos 45° · 2 s / √2 = s (0.0123 at 128²). (0, −45) likewise the bottom. The other pitched
  // views see only faces already seen at cos ≥ 0.707.
  for (std::size_t i : {4u, 8u}) {
    const double s = pixel_size(planner.camera_for(records[i].planned.angles, 128, 128));
    EXPECT_NEAR(records[i].planned.score, 0.5 * std::cos(45 * kDeg) + s, 0.002) << i;
    EXPECT_EQ(records[i].assessed, RefineType::kMinor);
  }
  for (std::size_t i : {5u, 6u, 7u, 9u, 10u, 11u}) {
    EXPECT_LT(records[i].planned.score, 1e-3) << i;
    EXPECT_EQ(records[i].assessed, RefineType::kSkip);
    EXPECT_FALSE(records[i].refined);
  }
  // Every face seen at ≥ 0.707 after the main schedule: no greedy view remains worth refining.
  EXPECT_EQ(records.size(), 12u);
  EXPECT_EQ(planner.refined().size(), 6u);
  EXPECT_GE(cube_coverage(planner.refined_cameras(), 0.5), 0.99);
  EXPECT_GE(seen_share_from_axes(planner, cube, 0.5), 0.99);
  for (double s : planner.candidate_scores()) EXPECT_LE(s, 0.02);
}

TEST(ViewPlanner, GreedyChoicesCoverACubeFromOneView) {
  // Only the front view scheduled: the greedy phase has to find the other five faces.
  const Mesh cube = make_cube(0.8f);
  PlannerOptions o = small_options();
  o.main_views = {{0.0, 0.0}};
  o.seed = 3;
  ViewPlanner planner(cube, o);
  const auto records = run_loop(planner, 128);
  ASSERT_GE(records.size(), 3u);
  EXPECT_EQ(records[0].planned.source, PlannedView::Source::kMainSchedule);
  double previous = 1.0;
  std::vector<int> chosen;
  for (std::size_t i = 1; i < records.size(); ++i) {
    const PlannedView& v = records[i].planned;
    EXPECT_EQ(v.source, PlannedView::Source::kCandidate);
    EXPECT_NE(v.type, RefineType::kSkip);  // the planner never proposes a skip
    EXPECT_GT(v.score, 0.02);
    // Scores only fall: the refined set grows and the pool shrinks.
    EXPECT_LE(v.score, previous);
    previous = v.score;
    EXPECT_EQ(v.angles, planner.candidates()[static_cast<std::size_t>(v.index)]);
    EXPECT_EQ(std::count(chosen.begin(), chosen.end(), v.index), 0);  // each candidate once
    chosen.push_back(v.index);
  }
  EXPECT_LE(records.size(), 20u);
  // The refined set is exactly the proposals the loop refined (skipped ones left out).
  const auto refined_count =
      std::count_if(records.begin(), records.end(), [](const LoopRecord& r) { return r.refined; });
  EXPECT_EQ(planner.refined().size(), static_cast<std::size_t>(refined_count));
  EXPECT_GE(cube_coverage(planner.refined_cameras(), 0.5), 0.99);
  EXPECT_GE(seen_share_from_axes(planner, cube, 0.5), 0.99);
  // Where it stopped, every remaining candidate scores at most 0.02.
  for (double s : planner.candidate_scores()) {
    if (!std::isnan(s)) {
      EXPECT_LE(s, 0.02);
    }
  }

  // Reproducible for a seed: a second planner makes the same choices.
  ViewPlanner again(cube, o);
  const auto records2 = run_loop(again, 128);
  ASSERT_EQ(records2.size(), records.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ(records2[i].planned.angles, records[i].planned.angles);
    EXPECT_EQ(records2[i].planned.score, records[i].planned.score);
  }
}

TEST(ViewPlanner, CandidateScoresAgreeWithTheirAssessment) {
  // The scoring pass (early-stopped seen cosine, reused buffers, parallel over candidates) and the
  // public seen_cosine → refinement_mask → view_score chain give the same numbers.
  const Mesh& spot = load_spot();
  PlannerOptions o = small_options(64, 128);
  o.pool_size = 24;
  ViewPlanner planner(spot, o);
  for (const ViewAngles v : {ViewAngles{0, 0}, ViewAngles{120, 30}, ViewAngles{250, -40}}) {
    planner.mark_refined(planner.camera_for(v, 160, 160));
  }
  const auto scores = planner.candidate_scores();
  int partly_refined = 0;
  for (std::size_t i = 0; i < scores.size(); ++i) {
    const ViewAssessment a = planner.assess(planner.candidates()[i], 64, 64);
    EXPECT_NEAR(scores[i], a.score, 1e-12) << i;
    partly_refined += a.score > 0.05 && a.score < 0.5 ? 1 : 0;
  }
  EXPECT_GT(partly_refined, 0);
}

TEST(ViewPlanner, AlreadyRefinedFrontalSurfaceScoresZero) {
  const Mesh quad = bare_quad(0.5f);
  PlannerOptions o = small_options();
  o.main_views = {};
  ViewPlanner planner(quad, o);
  EXPECT_NEAR(planner.assess({kQuadFront, 0.0}, 96, 96).score, 1.0, 1e-6);
  planner.mark_refined(planner.camera_for({kQuadFront, 0.0}, 96, 96));
  for (const ViewAngles v : {ViewAngles{kQuadFront, 0.0}, ViewAngles{kQuadFront + 30.0, 10.0},
                             ViewAngles{kQuadFront - 45.0, -20.0}}) {
    const ViewAssessment a = planner.assess(v, 128, 128);
    EXPECT_LT(a.score, 1e-3) << v.yaw_deg;
    EXPECT_EQ(a.type, RefineType::kSkip);
    EXPECT_EQ(count_set(a.mask), 0);
    EXPECT_EQ(a.mask.width(), 128);
  }
  // Only the back side is left, and no candidate on the front half scores.
  const auto scores = planner.candidate_scores();
  for (std::size_t i = 0; i < scores.size(); ++i) {
    if (direction_of(planner.candidates()[i]).z() > 0.2) {
      EXPECT_LT(scores[i], 1e-3);
    }
  }
}

TEST(ViewPlanner, SuppliedDepthMapsAndSetMeshAgreeWithRenderedOnes) {
  // The loop passes the depth map it rendered; a planner that renders its own gets the same scores
  // (up to resolution effects). After set_mesh both re-render against the new mesh and agree
  // exactly with a fresh planner of the new mesh that saw the same cameras.
  const Mesh cube = make_cube();
  PlannerOptions o = small_options(64, 128);
  ViewPlanner supplied(cube, o);
  ViewPlanner rendered(cube, o);
  const MeshRenderer renderer(cube);
  for (const ViewAngles v : {ViewAngles{0, 0}, ViewAngles{90, 30}}) {
    const Camera c = supplied.camera_for(v, 200, 200);
    supplied.mark_refined(c, renderer.render(c).depth);
    rendered.mark_refined(c);
  }
  EXPECT_EQ(supplied.refined()[0].depth.width(), 200);
  EXPECT_EQ(rendered.refined()[0].depth.width(), 128);
  const auto a = supplied.candidate_scores();
  const auto b = rendered.candidate_scores();
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 0.01) << i;

  // The mesh changes: a cube twice as tall. The seen set stays the list of cameras.
  Mesh tall = make_cube();
  for (auto& p : tall.positions) p.y() *= 2.0f;
  normalize_mesh(tall);
  supplied.set_mesh(tall, std::make_shared<const MeshRenderer>(tall));
  ViewPlanner fresh(tall, o);
  for (const Camera& c : supplied.refined_cameras()) fresh.mark_refined(c);
  EXPECT_EQ(supplied.refined()[0].depth.width(), 128);
  const auto after = supplied.candidate_scores();
  const auto expected = fresh.candidate_scores();
  for (std::size_t i = 0; i < after.size(); ++i) EXPECT_EQ(after[i], expected[i]) << i;
  // The new mesh is what is scored: the front face is now twice as tall but still seen.
  const ViewAssessment front = supplied.assess({0, 0}, 64, 64);
  EXPECT_LT(front.score, 0.01);
  EXPECT_EQ(front.camera.half_extent, fit_camera(tall, 0, 0, 64, 64).half_extent);
}

TEST(ViewPlanner, RestoredStateContinuesTheSchedule) {
  const Mesh cube = make_cube();
  PlannerOptions o = small_options(64, 128);
  o.main_views = {{0, 0}, {180, 0}};
  o.seed = 9;
  ViewPlanner a(cube, o);
  for (int i = 0; i < 4; ++i) {
    const auto v = a.next_view();
    ASSERT_TRUE(v.has_value());
    a.mark_refined(a.camera_for(v->angles, 96, 96));
  }
  const PlannerState saved = a.state();
  EXPECT_EQ(saved.main_views_done, 2);
  EXPECT_EQ(saved.proposed.size(), 2u);

  // A resumed planner: the same options, the refined cameras re-marked, the state restored.
  ViewPlanner b(cube, o);
  for (const Camera& c : a.refined_cameras()) b.mark_refined(c);
  b.restore(saved);
  EXPECT_EQ(b.state(), saved);
  while (true) {
    const auto va = a.next_view();
    const auto vb = b.next_view();
    ASSERT_EQ(va.has_value(), vb.has_value());
    if (!va) break;
    EXPECT_EQ(va->index, vb->index);
    EXPECT_EQ(va->score, vb->score);
    a.mark_refined(a.camera_for(va->angles, 96, 96));
    b.mark_refined(b.camera_for(vb->angles, 96, 96));
  }
  EXPECT_THROW(b.restore({.main_views_done = 3, .proposed = {}}), InputError);
  EXPECT_THROW(b.restore({.main_views_done = 0, .proposed = {100}}), InputError);
  EXPECT_THROW(b.restore({.main_views_done = -1, .proposed = {}}), InputError);
}

TEST(ViewPlanner, RejectsBadInput) {
  const Mesh cube = make_cube();
  EXPECT_THROW(ViewPlanner(Mesh{}), InputError);
  EXPECT_THROW(ViewPlanner(Mesh{}, std::make_shared<const MeshRenderer>(cube)), InputError);
  EXPECT_THROW(ViewPlanner(cube, nullptr), InputError);
  auto bad = [&](auto edit) {
    PlannerOptions o = small_options();
    edit(o);
    EXPECT_THROW(ViewPlanner(cube, o), InputError);
  };
  bad([](PlannerOptions& o) { o.pool_size = 0; });
  bad([](PlannerOptions& o) { o.scoring_resolution = 0; });
  bad([](PlannerOptions& o) { o.visibility_resolution = 0; });
  bad([](PlannerOptions& o) { o.fill = 0.0; });
  bad([](PlannerOptions& o) { o.relative_depth_tolerance = -1.0; });
  bad([](PlannerOptions& o) { o.min_seen_cosine = 2.0; });
  bad([](PlannerOptions& o) { o.mask.close_size = 6; });
  bad([](PlannerOptions& o) { o.thresholds.minor = 0.9; });
  bad([](PlannerOptions& o) { o.main_views = {{0.0, 120.0}}; });
  bad([](PlannerOptions& o) { o.main_views = {{std::nan(""), 0.0}}; });

  ViewPlanner planner(cube, small_options());
  EXPECT_THROW((void)planner.assess({0, 0}, 0, 0), InputError);
  EXPECT_THROW((void)planner.assess({0, 0}, 64, -1), InputError);
  EXPECT_THROW((void)planner.camera_for({0, 0}, 0, 64), InputError);
  Camera c = planner.camera_for({0, 0}, 32, 32);
  EXPECT_THROW(planner.mark_refined(c, Image(16, 16, 1)), InputError);
  EXPECT_THROW(planner.mark_refined(c, Image(32, 32, 3)), InputError);
  Camera zero = c;
  zero.width = 0;
  EXPECT_THROW(planner.mark_refined(zero), InputError);
  zero = c;
  zero.half_extent = 0.0;
  EXPECT_THROW(planner.mark_refined(zero), InputError);
  EXPECT_TRUE(planner.refined().empty());  // failed calls leave the refined set alone
  planner.mark_refined(c);
  const auto before = planner.candidate_scores();
  EXPECT_THROW(planner.set_mesh(Mesh{}, std::make_shared<const MeshRenderer>(cube)), InputError);
  EXPECT_THROW(planner.set_mesh(cube, nullptr), InputError);
  EXPECT_EQ(planner.candidate_scores(), before);  // a failed set_mesh keeps the old mesh
  EXPECT_EQ(planner.refined().size(), 1u);
  GBuffer g = render_gbuffer(cube, c);
  g.cosine = Image(8, 8, 1);
  EXPECT_THROW((void)planner.assess(g), InputError);
}

// Real asset: spot, the main schedule then the greedy phase at a reduced resolution, and the time
// to score the whole pool at the default 256² after the 12 main views (printed, not asserted).
TEST(ViewPlanner, SpotMainScheduleThenGreedy) {
  const Mesh& spot = load_spot();
  const auto renderer = std::make_shared<const MeshRenderer>(spot);

  PlannerOptions full;  // defaults: 256² scoring, 512² visibility
  ViewPlanner timed(spot, renderer, full);
  for (const ViewAngles& v : main_schedule()) timed.mark_refined(timed.camera_for(v, 512, 512));
  const auto t0 = std::chrono::steady_clock::now();
  const auto scores = timed.candidate_scores();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("[ planner ] spot: scored %zu candidates at 256^2 after 12 views in %.3f s\n",
              scores.size(), seconds);
  RecordProperty("score_100_candidates_256_seconds", std::to_string(seconds));
  for (double s : scores) {
    EXPECT_GE(s, 0.0);
    EXPECT_LE(s, 1.0);
  }

  PlannerOptions o = small_options(96, 192);
  ViewPlanner planner(spot, renderer, o);
  const auto records = run_loop(planner, 128);
  ASSERT_GE(records.size(), 12u);
  EXPECT_EQ(records[0].assessed, RefineType::kSignificant);
  {
    // Nothing is refined before the first view: the mask is the whole foreground and the score
    // the mean of the view's cosine map.
    const GBuffer g = renderer->render(planner.camera_for(main_schedule()[0], 96, 96));
    double cosine = 0.0;
    double area = 0.0;
    for (int y = 0; y < 96; ++y) {
      for (int x = 0; x < 96; ++x) {
        cosine += g.cosine.at(y, x);
        area += g.foreground.at(y, x);
      }
    }
    EXPECT_NEAR(records[0].planned.score, cosine / area, 1e-9);
    EXPECT_GT(records[0].planned.score, 0.5);
  }
  double previous = 1.0;
  for (std::size_t i = 12; i < records.size(); ++i) {
    EXPECT_GT(records[i].planned.score, 0.02);
    EXPECT_LE(records[i].planned.score, previous);
    previous = records[i].planned.score;
  }
  EXPECT_LT(records.size(), 40u);
  for (double s : planner.candidate_scores()) {
    if (!std::isnan(s)) {
      EXPECT_LE(s, 0.02);
    }
  }
  std::printf("[ planner ] spot at 96^2: %zu views proposed (%zu greedy), %zu refined\n",
              records.size(), records.size() - 12, planner.refined().size());
}

}  // namespace
}  // namespace e3d
