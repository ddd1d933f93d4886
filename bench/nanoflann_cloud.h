// SPDX-License-Identifier: MIT
// nanoflann over nkd's point arrays, as the nearest-neighbour benches give it the same points.
#pragma once
#include <nanoflann.hpp>
#include <vector>

#include "nkd/core/vec.h"

namespace nkd::bench {

struct PointCloudAdaptor {
  const std::vector<Vec3>* p;
  size_t kdtree_get_point_count() const { return p->size(); }
  float kdtree_get_pt(size_t i, size_t d) const { return (*p)[i][int(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;  // nanoflann computes the box itself
  }
};
using NanoTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, PointCloudAdaptor>,
                                                     PointCloudAdaptor, 3, uint32_t>;

}  // namespace nkd::bench
