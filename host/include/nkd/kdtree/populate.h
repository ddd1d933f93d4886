// SPDX-License-Identifier: MIT
// Hierarchy population (paper §4.4): a tree's splits stay as they are and every primitive is
// distributed to the leaves it falls in. Valid for any primitive subset because k-d nodes do not
// overlap, so a top tree inferred on samples can hold the full scene.
#pragma once
#include <vector>

#include "nkd/geometry/mesh.h"
#include "nkd/kdtree/kdtree.h"
#include "nkd/kdtree/point_record.h"

namespace nkd {

/// Same structure, leaves refilled with `points` (indices into it); bounds grow to contain them.
/// `leaf_tight`, where given, receives per node the bounds of the points in it (leaves; inner
/// nodes get an empty box), found in the same pass. `records`, where given, receives the points as
/// records in the same order as the references (for expand_leaves_points), written by the same
/// scatter instead of gathered again later.
KdTree populate_points(const KdTree& tree, const std::vector<Vec3>& points, std::vector<Bounds>* leaf_tight = nullptr,
                       PointRecords* records = nullptr);

/// Same structure, leaves refilled with the triangles of `mesh` their node-clipped bounds reach
/// (each leaf's list in triangle order), the root box grown to the mesh's bounds.
KdTree populate_triangles(const KdTree& tree, const Mesh& mesh);

/// The leaf of `tree` a point falls in (point location, no backtracking).
uint32_t locate_leaf(const KdTree& tree, const Vec3& p);

}  // namespace nkd
