// SPDX-License-Identifier: MIT
// The surface-VVH point builder (nkd/kdtree/build_svh.h): in place over an id array, both threads
// busy through fork_join below the root.
#include "nkd/kdtree/build_svh.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/rng.h"

namespace nkd {

float estimate_query_radius(const std::vector<Vec3>& points, uint64_t seed) {
  const size_t n = points.size();
  if (n < 2) return 0.0f;
  // Exact nearest distances of 256 probes: the points sorted along their longest axis, each probe
  // scanning outwards until the gap on that axis alone exceeds its best distance.
  Bounds box;
  for (const Vec3& p : points) box.grow(p);
  const Vec3 e = box.extent();
  const int axis = e.x >= e.y && e.x >= e.z ? 0 : e.y >= e.z ? 1 : 2;
  std::vector<Vec3> sorted(points);
  std::sort(sorted.begin(), sorted.end(), [axis](const Vec3& a, const Vec3& b) { return a[axis] < b[axis]; });
  Rng rng(seed);
  std::vector<float> d;
  for (int k = 0; k < 256; ++k) {
    const size_t i = size_t(rng.below(n));
    float best = std::numeric_limits<float>::infinity();
    auto visit = [&](size_t j) {
      const Vec3 v = sorted[j] - sorted[i];
      if (v[axis] * v[axis] >= best) return false;
      best = std::min(best, v.x * v.x + v.y * v.y + v.z * v.z);
      return true;
    };
    for (size_t j = i + 1; j < n && visit(j); ++j) {
    }
    for (size_t j = i; j-- > 0 && visit(j);) {
    }
    d.push_back(std::sqrt(best));
  }
  std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
  return d[d.size() / 2];
}

namespace {

struct Choice {
  int axis = -1;
  float pos = 0;
  double cost = std::numeric_limits<double>::infinity();
  double extent = 0;
};

// The points' coordinates in SoA arrays kept in node order with their ids: a node is a range
// [b, e), its coordinates are contiguous, and a split partitions the four arrays in place.
class SvhBuilder {
 public:
  SvhBuilder(const std::vector<Vec3>& p, const std::vector<uint32_t>& ids, const SvhOptions& o, float r)
      : o_(o), r_(r), id_(ids) {
    for (int a = 0; a < 3; ++a) c_[a].resize(ids.size());
    for (size_t i = 0; i < ids.size(); ++i)
      for (int a = 0; a < 3; ++a) c_[a][i] = p[ids[i]][a];
  }
  const std::vector<uint32_t>& ids() const { return id_; }

  void build(size_t b, size_t e, const Bounds& box, int depth, std::vector<KdNode>& nodes) {
    const size_t n = e - b;
    const Choice c = n <= o_.min_leaf || depth >= o_.max_depth ? Choice() : best(b, n, box);
    if (c.axis < 0 || !(c.cost < o_.cost_intersect * double(n))) {
      KdNode leaf;
      leaf.a = uint32_t(b);
      leaf.b = uint32_t(n);
      nodes.push_back(leaf);
      return;
    }
    const size_t mid = partition(b, e, c.axis, c.pos);
    const size_t self = nodes.size();
    KdNode inner;
    inner.axis = uint32_t(c.axis);
    inner.split = c.pos;
    nodes.push_back(inner);
    Bounds lb = box, rb = box;
    lb.hi[c.axis] = c.pos;
    rb.lo[c.axis] = c.pos;
    if (n < 65536) {  // serial below: the fork's cost is not worth it
      build(b, mid, lb, depth + 1, nodes);
      nodes[self].a = uint32_t(nodes.size());
      build(mid, e, rb, depth + 1, nodes);
      return;
    }
    std::vector<KdNode> right;
    fork_join(
        true, [&] { build(b, mid, lb, depth + 1, nodes); }, [&] { build(mid, e, rb, depth + 1, right); });
    nodes[self].a = uint32_t(nodes.size());
    const uint32_t off = uint32_t(nodes.size());
    for (KdNode k : right) {
      if (!k.is_leaf()) k.a += off;
      nodes.push_back(k);
    }
  }

 private:
  // Points with coordinate < pos on `axis` first (Hoare: swaps in the four arrays).
  size_t partition(size_t b, size_t e, int axis, float pos) {
    const std::vector<float>& key = c_[axis];
    size_t i = b, j = e;
    while (true) {
      while (i < j && key[i] < pos) ++i;
      while (i < j && !(key[j - 1] < pos)) --j;
      if (i >= j) return i;
      --j;
      for (int a = 0; a < 3; ++a) std::swap(c_[a][i], c_[a][j]);
      std::swap(id_[i], id_[j]);
      ++i;
    }
  }

  // The best split over the three axes: sorted coordinates (all of them, or a strided sample
  // whose counts stand for n / m points each), a sweep with two pointers for the bands.
  Choice best(size_t b, size_t n, const Bounds& box) const {
    const size_t m = n <= o_.exact_below ? n : std::min(n, o_.sample);
    const double scale = double(n) / double(m);
    thread_local std::vector<float> c;
    c.resize(m);
    Choice bestc;
    for (int a = 0; a < 3; ++a) {
      const float* src = c_[a].data() + b;
      if (m == n)
        std::copy(src, src + n, c.begin());
      else
        for (size_t k = 0; k < m; ++k) c[k] = src[k * n / m];
      std::sort(c.begin(), c.end());
      if (!(c.front() < c.back())) continue;
      const double extent = double(box.hi[a]) - double(box.lo[a]);
      // With `up` the first index >= p + r and `down` the first >= p - r, the weighted counts are
      // (N(L) + band_R) N(L) + (N(R) + band_L) N(R) = up i + (m - down)(m - i), in sample units.
      size_t up = 0, down = 0, best_q = std::numeric_limits<size_t>::max();
      float best_p = 0;
      for (size_t i = 1; i < m; ++i) {
        if (!(c[i - 1] < c[i])) continue;
        // Candidates midway between distinct coordinates (a plane in a gap sits away from both
        // sides); c[i] where the midpoint rounds onto c[i - 1].
        float p = c[i - 1] + 0.5f * (c[i] - c[i - 1]);
        if (!(c[i - 1] < p)) p = c[i];
        while (up < m && c[up] < p + r_) ++up;
        while (down < m && c[down] < p - r_) ++down;
        const size_t q = up * i + (m - down) * (m - i);
        if (q < best_q) best_q = q, best_p = p;
      }
      const double cost = o_.cost_traversal + o_.cost_intersect * double(best_q) * scale * scale / double(n);
      if (cost < bestc.cost || (cost == bestc.cost && extent > bestc.extent)) bestc = Choice{a, best_p, cost, extent};
    }
    return bestc;
  }

  const SvhOptions& o_;
  const float r_;
  std::vector<float> c_[3];
  std::vector<uint32_t> id_;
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
  if (ids.empty()) {
    t.nodes.push_back(KdNode{0.0f, KdNode::kLeaf, 0, 0});
    return t;
  }
  SvhBuilder b(points, ids, o, o.radius);
  b.build(0, ids.size(), box, 0, t.nodes);
  t.prim_indices = b.ids();
  return t;
}

bool ball_meets_box(const Vec3& q, float r, const Bounds& b) {
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double d = std::max({double(b.lo[a]) - double(q[a]), 0.0, double(q[a]) - double(b.hi[a])});
    d2 += d * d;
  }
  return d2 <= double(r) * double(r);
}

SurfaceCosts surface_node_costs(const KdTree& tree, const std::vector<Vec3>& queries, float r, double cost_traversal,
                                double cost_intersect) {
  SurfaceCosts out;
  const size_t n = tree.nodes.size();
  out.cost.assign(n, 0.0);
  out.hits.assign(n, 0);
  if (n == 0) return out;
  const std::vector<Bounds> boxes = tree.node_bounds();
  // Hits: the query list filtered down the tree (a query near a child's box is near its parent's),
  // one buffer per depth.
  std::vector<std::vector<uint32_t>> level(1);
  for (uint32_t i = 0; i < queries.size(); ++i)
    if (ball_meets_box(queries[i], r, boxes[0])) level[0].push_back(i);
  std::function<void(uint32_t, size_t)> visit = [&](uint32_t i, size_t d) {
    out.hits[i] = uint32_t(level[d].size());
    const KdNode& nd = tree.nodes[i];
    if (nd.is_leaf()) return;
    if (level.size() <= d + 1) level.emplace_back();
    for (uint32_t c : {i + 1, nd.right()}) {
      std::vector<uint32_t>& sub = level[d + 1];
      sub.clear();
      for (uint32_t q : level[d])
        if (ball_meets_box(queries[q], r, boxes[c])) sub.push_back(q);
      visit(c, d + 1);
    }
  };
  visit(0, 0);
  for (size_t k = n; k-- > 0;) {
    const KdNode& nd = tree.nodes[k];
    if (nd.is_leaf()) {
      out.cost[k] = cost_intersect * double(nd.count());
    } else {
      const double h = out.hits[k];
      out.cost[k] = h > 0 ? cost_traversal + (double(out.hits[k + 1]) * out.cost[k + 1] +
                                              double(out.hits[nd.right()]) * out.cost[nd.right()]) /
                                                 h
                          : cost_traversal;
    }
  }
  return out;
}

double surface_local_cost(const KdTree& tree, const std::vector<Vec3>& points, float r, double cost_traversal,
                          double cost_intersect) {
  if (tree.nodes.empty() || points.empty()) return 0.0;
  const std::vector<PrimRange> range = node_prim_ranges(tree);
  std::vector<double> cost(tree.nodes.size());
  for (size_t k = tree.nodes.size(); k-- > 0;) {
    const KdNode& nd = tree.nodes[k];
    const double n = double(range[k].size());
    if (nd.is_leaf() || n == 0) {
      cost[k] = cost_intersect * n;
      continue;
    }
    const float up = nd.split + r, down = nd.split - r;
    double nl = 0, nr = 0;
    for (uint32_t j = range[k].begin; j < range[k].end; ++j) {
      const float c = points[tree.prim_indices[j]][int(nd.axis)];
      nl += c < up ? 1 : 0;
      nr += c >= down ? 1 : 0;
    }
    cost[k] = cost_traversal + (nl * cost[k + 1] + nr * cost[nd.right()]) / n;
  }
  return cost[0] / (cost_intersect * double(points.size()));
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
