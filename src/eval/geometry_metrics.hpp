#pragma once
// Geometry metrics of the evaluation (issue 7): Chamfer distances, normal consistency and F-score
// between surface samples, the overlap of bounding boxes, and the angular error of normal maps.

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace e3d {

// Points drawn uniformly by area on a mesh's surface, with the unit normal of the face each lies
// on (counter-clockwise winding) and that face's index.
struct SurfaceSamples {
  std::vector<Eigen::Vector3f> points;
  std::vector<Eigen::Vector3f> normals;
  std::vector<std::uint32_t> faces;
};

// `count` samples: a face chosen with probability proportional to its area, then a point uniform
// on it (barycentrics (1 − √r1, √r1 (1 − r2), √r1 r2)). Drawn from std::mt19937_64 seeded with
// `seed`, so the same mesh and seed give the same samples (a model against itself: distance 0).
// Throws InputError for count < 1 or a mesh whose total area is zero or not finite.
SurfaceSamples sample_surface(const Mesh& mesh, int count, std::uint64_t seed);

// Between samples A of a model and B of the reference, with d(p, X) the Euclidean distance from p
// to its nearest sample in X and n(p, X) that sample's normal:
//   chamfer_l2 = ½ (mean_{a∈A} d(a, B)² + mean_{b∈B} d(b, A)²)   — mean squared distance
//   chamfer_l1 = ½ (mean_{a∈A} d(a, B)  + mean_{b∈B} d(b, A))    — mean distance
//   normal_consistency = ½ (mean_{a∈A} |n_a · n(a, B)| + mean_{b∈B} |n_b · n(b, A)|)
//   precision = fraction of a ∈ A with d(a, B) < τ,  recall = fraction of b ∈ B with d(b, A) < τ,
//   fscore = 2 P R / (P + R)  (0 when P + R = 0)
// Chamfer-L2 is the mean of *squared* distances, averaged over both directions, as in Mescheder
// et al., "Occupancy Networks" (CVPR 2019) and the point-cloud literature that names its
// variants by the norm (Chamfer-L1 there is the mean of distances, kept here as chamfer_l1).
// Normal consistency takes the absolute cosine (Occupancy Networks), so a model wound inside out
// is not penalised. F-score follows Tatarchenko et al., "What do single-view 3D reconstruction
// networks learn?" (CVPR 2019) and Knapitsch et al., Tanks and Temples (2017).
// For two samplings of one sphere of radius r, and A shifted by t (|t| < r) against B:
// chamfer_l2 → |t|²/3 as the sample counts grow (tests rely on this).
// Distances are to the nearest *sample*, not to the surface, so even two samplings of one surface
// have a Chamfer floor of about 1/(π ρ) (ρ samples per unit area, the squared nearest-neighbour
// distance of a random point set): compare numbers only at equal sample counts. (Spot's 20%
// decimation: Chamfer-L2 3.6e-5 at 20k samples, 8.9e-6 at 200k.) The same seed for both meshes
// makes a mesh against itself exactly 0.
// Nearest neighbours by exact search (Open3D's KDTreeFlann), queries in parallel.
struct GeometryMetrics {
  double chamfer_l2 = 0.0;
  double chamfer_l1 = 0.0;
  double normal_consistency = 0.0;
  double precision = 0.0;
  double recall = 0.0;
  double fscore = 0.0;
  double threshold = 0.0;  // τ
};

// Throws InputError for empty sample sets, points and normals of different counts, or τ ≤ 0 or
// not finite.
GeometryMetrics compare_samples(const SurfaceSamples& model, const SurfaceSamples& reference,
                                double threshold);

// Volume of the intersection over the volume of the union of two axis-aligned boxes, in [0, 1];
// 0 when either box has zero volume (a flat box, e.g. a single quad, overlaps nothing by volume,
// so callers checking flat models should expand the boxes first: see inflate).
double box_iou(const Bounds& a, const Bounds& b);
// The box grown by `margin` on every side.
Bounds inflate(const Bounds& box, float margin);

// Mean angular error, in degrees, between two view-space normal maps (H×W×3 unit normals, as
// GBuffer::normal) over the pixels where both foreground masks (H×W×1, > 0.5) are set:
// mean of the angle between n_a and n_b, computed as atan2(|n_a × n_b|, n_a · n_b) (which is
// acos(n_a · n_b) for unit vectors, but exact near 0°). Returns NaN when no pixel is foreground in
// both.
// Throws InputError for maps or masks of mismatched sizes or channel counts.
double normal_angle_deg(const Image& normals_a, const Image& foreground_a, const Image& normals_b,
                        const Image& foreground_b);

}  // namespace e3d
