// SPDX-License-Identifier: MIT
// The surface-VVH point builder (nkd/kdtree/build_svh.h): in place over an id array, both threads
// busy through fork_join below the root.
#include "nkd/kdtree/build_svh.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/rng.h"

namespace nkd {

namespace {

// The median over `probes` of the distance to the nearest other point among the first m of `sub`.
float median_nearest(const std::vector<Vec3>& sub, size_t m, const std::vector<size_t>& probes) {
  std::vector<float> d;
  for (size_t i : probes) {
    float best = std::numeric_limits<float>::infinity();
    for (size_t j = 0; j < m; ++j)
      if (j != i) {
        const Vec3 v = sub[j] - sub[i];
        best = std::min(best, v.x * v.x + v.y * v.y + v.z * v.z);
      }
    d.push_back(std::sqrt(best));
  }
  std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
  return d[d.size() / 2];
}

}  // namespace

float estimate_query_radius(const std::vector<Vec3>& points, uint64_t seed) {
  const size_t n = points.size();
  if (n < 2) return 0.0f;
  // Up to 64K points exactly; above, on a random subsample of s and of s / 4 points, whose
  // distances give the sample's dimension (the distance scales as m^(-1/dim): 2 on a surface),
  // extrapolated to all n points. 256 probes, taken among the first s / 4.
  const size_t s = std::min<size_t>(n, 65536), q = std::max<size_t>(2, s / 4);
  Rng rng(seed);
  std::vector<Vec3> sub(s);
  for (size_t i = 0; i < s; ++i) sub[i] = points[s == n ? i : size_t(rng.below(n))];
  std::vector<size_t> probes;
  for (int k = 0; k < 256; ++k) probes.push_back(size_t(rng.below(s == n ? n : q)));
  const float full = median_nearest(sub, s, probes);
  if (s == n || !(full > 0)) return full;
  const float quarter = median_nearest(sub, q, probes);
  const double ratio = quarter > full ? double(quarter) / double(full) : 1.0;
  const double dim = ratio > 1.0 ? std::clamp(std::log(double(s) / double(q)) / std::log(ratio), 1.0, 3.0) : 3.0;
  return float(double(full) * std::pow(double(s) / double(n), 1.0 / dim));
}

namespace {

struct Choice {
  int axis = -1;
  float pos = 0;
  double cost = std::numeric_limits<double>::infinity();
  double extent = 0;
};

class SvhBuilder {
 public:
  SvhBuilder(const std::vector<Vec3>& p, const SvhOptions& o, float r) : p_(p), o_(o), r_(r) {}

  void build(uint32_t* ids, size_t n, const Bounds& box, int depth, std::vector<KdNode>& nodes, size_t first) {
    const Choice c = n <= o_.min_leaf || depth >= o_.max_depth ? Choice() : best(ids, n, box);
    if (c.axis < 0 || !(c.cost < o_.cost_intersect * double(n))) {
      KdNode leaf;
      leaf.a = uint32_t(first);
      leaf.b = uint32_t(n);
      nodes.push_back(leaf);
      return;
    }
    uint32_t* mid = std::partition(ids, ids + n, [&](uint32_t i) { return p_[i][c.axis] < c.pos; });
    const size_t nl = size_t(mid - ids);
    const size_t self = nodes.size();
    KdNode inner;
    inner.axis = uint32_t(c.axis);
    inner.split = c.pos;
    nodes.push_back(inner);
    Bounds lb = box, rb = box;
    lb.hi[c.axis] = c.pos;
    rb.lo[c.axis] = c.pos;
    if (n < 65536) {  // serial below: the fork's cost is not worth it
      build(ids, nl, lb, depth + 1, nodes, first);
      nodes[self].a = uint32_t(nodes.size());
      build(mid, n - nl, rb, depth + 1, nodes, first + nl);
      return;
    }
    std::vector<KdNode> right;
    fork_join(
        true, [&] { build(ids, nl, lb, depth + 1, nodes, first); },
        [&] { build(mid, n - nl, rb, depth + 1, right, first + nl); });
    nodes[self].a = uint32_t(nodes.size());
    const uint32_t off = uint32_t(nodes.size());
    for (KdNode k : right) {
      if (!k.is_leaf()) k.a += off;
      nodes.push_back(k);
    }
  }

 private:
  // The best split over the three axes: sorted coordinates (all of them, or a strided sample
  // whose counts stand for n / m points each), a sweep with two pointers for the bands.
  Choice best(const uint32_t* ids, size_t n, const Bounds& box) const {
    const size_t m = n <= o_.exact_below ? n : std::min(n, o_.sample);
    const double scale = double(n) / double(m);
    std::vector<float> c(m);
    Choice bestc;
    for (int a = 0; a < 3; ++a) {
      for (size_t k = 0; k < m; ++k) c[k] = p_[ids[m == n ? k : k * n / m]][a];
      std::sort(c.begin(), c.end());
      if (!(c.front() < c.back())) continue;
      const double extent = double(box.hi[a]) - double(box.lo[a]);
      size_t up = 0, down = 0;  // first index >= b + r, first index >= b - r
      for (size_t i = 1; i < m; ++i) {
        if (!(c[i - 1] < c[i])) continue;
        // Candidates midway between distinct coordinates (a plane in a gap sits away from both
        // sides); c[i] where the midpoint rounds onto c[i - 1].
        float b = c[i - 1] + 0.5f * (c[i] - c[i - 1]);
        if (!(c[i - 1] < b)) b = c[i];
        while (up < m && c[up] < b + r_) ++up;
        while (down < m && c[down] < b - r_) ++down;
        const double nl = double(i) * scale, nr = double(m - i) * scale;
        const double band_r = double(up - i) * scale, band_l = double(i - down) * scale;
        const double cost =
            o_.cost_traversal + o_.cost_intersect * ((nl + band_r) * nl + (nr + band_l) * nr) / double(n);
        if (cost < bestc.cost || (cost == bestc.cost && extent > bestc.extent)) bestc = Choice{a, b, cost, extent};
      }
    }
    return bestc;
  }

  const std::vector<Vec3>& p_;
  const SvhOptions& o_;
  const float r_;
};

}  // namespace

KdTree build_svh_points(const std::vector<Vec3>& points, const std::vector<uint32_t>& ids, const Bounds& box,
                        const SvhOptions& opt) {
  if (opt.min_leaf < 1) throw InvalidArgument("svh builder: min_leaf must be at least 1");
  if (ids.size() > size_t(std::numeric_limits<uint32_t>::max()))
    throw InvalidArgument("svh builder: more than 2^32 points");
  SvhOptions o = opt;
  if (!(o.radius > 0)) {
    std::vector<Vec3> mine;
    mine.reserve(ids.size());
    for (uint32_t i : ids) mine.push_back(points[i]);
    o.radius = estimate_query_radius(mine);
  }
  KdTree t;
  t.kind = PrimKind::kPoints;
  t.bounds = box;
  t.prim_indices = ids;
  if (ids.empty()) {
    t.nodes.push_back(KdNode{0.0f, KdNode::kLeaf, 0, 0});
    return t;
  }
  SvhBuilder b(points, o, o.radius);
  b.build(t.prim_indices.data(), ids.size(), box, 0, t.nodes, 0);
  return t;
}

KdTree build_svh_points(const std::vector<Vec3>& points, const SvhOptions& opt, float* radius_used) {
  SvhOptions o = opt;
  if (!(o.radius > 0)) o.radius = estimate_query_radius(points);
  if (radius_used) *radius_used = o.radius;
  std::vector<uint32_t> ids(points.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  Bounds box;
  for (const Vec3& p : points) box.grow(p);
  return build_svh_points(points, ids, box, o);
}

}  // namespace nkd
