// SPDX-License-Identifier: MIT
// The surface VVH (issue 20 item 2): the greedy point builder with the VVH's node probability,
// measure(child) / measure(node) (the volume of the box grown by r), replaced by the share of the
// queries within r of the box. Queries are taken to be drawn like the points (surface samples), so
// the node's own points are the query sample: a child's probability counts its points plus those
// of its sibling within r of the plane. Points outside the node within r of it are not seen (their
// share is the same for both children's candidates of one node). With r the queries' typical
// search radius (estimate_query_radius), a split is cheap where few points sit near the plane
// and the two sides balance the point mass: no weight goes to empty space, where no query looks.
//
//   C(split) = ct + ci (P(L) N(L) + P(R) N(R)) / P(node),
//   P(L) = N(L) + #{p in R : p_a < b + r},  P(R) = N(R) + #{p in L : p_a >= b - r},  P(node) = N,
//
// leaves of at most min_leaf points (the bucket scan), a leaf also where no split costs less than
// ci N. Candidates: midway between consecutive distinct coordinates, of every point in nodes up to
// `exact_below` points, of a strided sample of `sample` (counts scaled) above; ties go to the axis of
// the larger extent.
#pragma once
#include <cstdint>
#include <vector>

#include "nkd/kdtree/cost.h"
#include "nkd/kdtree/kdtree.h"

namespace nkd {

struct SvhOptions {
  uint32_t min_leaf = 16;  ///< kDefaultBucket
  float radius = 0;        ///< world units; 0: estimate_query_radius
  int max_depth = 48;
  size_t exact_below = 1024;
  size_t sample = 1024;
  double cost_traversal = 1.2, cost_intersect = 1.0;
};

/// The queries' typical search radius for points drawn like `points`: the median distance from 256
/// of them (seeded) to their nearest other point, found exactly on a copy sorted along the longest
/// axis.
float estimate_query_radius(const std::vector<Vec3>& points, uint64_t seed = 1);

/// A tree's cost under the surface VVH with `queries` as the query sample: per node the queries
/// whose r-ball meets its box (hits), and C(node) = ci n for a leaf of n points, ct +
/// (hits(L) C(L) + hits(R) C(R)) / hits(node) for an inner node (ct where no query reaches it).
/// C(root) is in the units of the root's own hits, as node_costs' are of its measure.
struct SurfaceCosts {
  std::vector<double> cost;
  std::vector<uint32_t> hits;
};
SurfaceCosts surface_node_costs(const KdTree& tree, const std::vector<Vec3>& queries, float r, double cost_traversal,
                                double cost_intersect);

/// C(root) / (ci N) of a tree over `points` (prim_indices into them) with the surface VVH's local
/// weights, as the neural top's training prices a tree (NeuralConfig::surface_radius, the kernels'
/// surface_weight_forward): C = ci n for a leaf, ct + w_L C(L) + w_R C(R) for an inner node of n
/// points, w_L = #{p_a < b + r} / n and w_R = #{p_a >= b - r} / n over its points; the same
/// weights as build_svh_points' split cost. r in the points' units.
double surface_local_cost(const KdTree& tree, const std::vector<Vec3>& points, float r, double cost_traversal,
                          double cost_intersect);

/// Whether the ball of radius r around q meets box b (squared distance to the box <= r^2).
bool ball_meets_box(const Vec3& q, float r, const Bounds& b);

/// The surface-VVH tree over all points in their bounds; the radius used is written to *radius_used.
KdTree build_svh_points(const std::vector<Vec3>& points, const SvhOptions& opt, float* radius_used = nullptr);
/// The subtree over points[ids[i]] inside `box` (prim_indices hold the ids): the expansion of a
/// top tree's leaf. opt.radius 0: estimated from these points.
KdTree build_svh_points(const std::vector<Vec3>& points, const std::vector<uint32_t>& ids, const Bounds& box,
                        const SvhOptions& opt);

}  // namespace nkd
