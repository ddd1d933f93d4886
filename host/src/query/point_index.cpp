// SPDX-License-Identifier: MIT
#include "nkd/query/point_index.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"

namespace nkd {
namespace {

constexpr float kInfF = std::numeric_limits<float>::infinity();
// The incremental box distance is a float lower bound; shrink it by a few ulps before pruning so
// rounding can never drop a point whose own float distance ties or beats the current worst.
constexpr float kBoundSlack = 1.0f - 8 * std::numeric_limits<float>::epsilon();
constexpr size_t kGrain = 512;

// A point's coordinates indexed by axis as a load, not through glm's operator[] (a switch on the
// axis: data-dependent branches on every level of a descent, measurable in point location).
static_assert(sizeof(Vec3) == 3 * sizeof(float), "Vec3 is three packed floats");
inline const float* axes(const Vec3& p) { return &p.x; }

// The k best so far, ascending by (dist2, index), in a small sorted array.
struct KBest {
  Neighbor* out;
  int k;
  int n = 0;
  float worst() const { return n < k ? kInfF : out[k - 1].dist2; }
  void offer(float d2, uint32_t id) {
    Neighbor c{d2, id};
    if (n == k && !(c < out[k - 1])) return;
    int i = n < k ? n++ : k - 1;
    while (i > 0 && c < out[i - 1]) {
      out[i] = out[i - 1];
      --i;
    }
    out[i] = c;
  }
};

}  // namespace

std::vector<Vec3> PointIndex::points() const {
  std::vector<Vec3> out(pts_.size());
  const std::vector<uint32_t>& ids = tree_.prim_indices;
  for (size_t i = 0; i < ids.size(); ++i) out[ids[i]] = pts_[i];
  return out;
}

PointIndex::PointIndex(const KdTree& tree, const std::vector<Vec3>& points) : PointIndex(KdTree(tree), points) {}

PointIndex::PointIndex(KdTree&& moved, const std::vector<Vec3>& points) : tree_(std::move(moved)) {
  const KdTree& tree = tree_;
  if (tree.kind != PrimKind::kPoints) throw InvalidArgument("point index: the tree is not over points");
  if (tree.nodes.empty()) throw InvalidArgument("point index: empty tree");
  if (tree.depth() >= 127)
    throw InvalidArgument("point index: tree depth " + std::to_string(tree.depth()) + " above 126");
  const std::vector<uint32_t>& ids = tree.prim_indices;
  // References checked first (one sequential pass; the message names the first bad one), then the
  // points gathered in leaf order on every thread (a random read per point).
  const auto bad = std::find_if(ids.begin(), ids.end(), [&](uint32_t id) { return id >= points.size(); });
  if (bad != ids.end())
    throw InvalidArgument("point index: tree references point " + std::to_string(*bad) + " of " +
                          std::to_string(points.size()));
  pts_ = RawBuffer<Vec3>(ids.size());
  parallel_for(ids.size(), 1 << 14, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) pts_[i] = points[ids[i]];
  });
  // The search tree: the same tree with every subtree of at most kBucket points collapsed into one
  // leaf over its (contiguous, pre-order) range. A handful of distance tests is cheaper than
  // descending the last levels of a VVH tree, whose leaves hold about one point each. The answers
  // are the same; locate() keeps the tree's own leaves.
  const std::vector<KdNode>& in = tree.nodes;
  // Per node: points below it and the [lo, hi) range of their references (empty subtrees ignored).
  std::vector<uint32_t> size(in.size(), 0), lo(in.size(), UINT32_MAX), hi(in.size(), 0);
  for (size_t i = in.size(); i-- > 0;) {
    if (in[i].is_leaf()) {
      size[i] = in[i].count();
      if (size[i]) lo[i] = in[i].first(), hi[i] = in[i].first() + in[i].count();
    } else {
      uint32_t l = uint32_t(i + 1), r = in[i].right();
      size[i] = size[l] + size[r];
      lo[i] = std::min(lo[l], lo[r]);
      hi[i] = std::max(hi[l], hi[r]);
    }
  }
  search_.reserve(in.size());
  std::vector<std::pair<uint32_t, uint32_t>> stack = {{0u, UINT32_MAX}};  // (node, parent in search_)
  while (!stack.empty()) {
    auto [i, parent] = stack.back();
    stack.pop_back();
    if (parent != UINT32_MAX) search_[parent].a = uint32_t(search_.size());  // the right child lands here
    // Collapse only where the references are one contiguous range (every builder here writes
    // leaves in pre-order, so they are; a tree from elsewhere keeps its nodes).
    bool contiguous = size[i] == 0 || hi[i] - lo[i] == size[i];
    if (in[i].is_leaf() || (size[i] <= kBucket && contiguous)) {
      KdNode leaf;
      leaf.a = size[i] ? lo[i] : 0;
      leaf.b = size[i];
      search_.push_back(leaf);
      continue;
    }
    uint32_t self = uint32_t(search_.size());
    search_.push_back(in[i]);
    stack.push_back({in[i].right(), self});  // visited after the whole left subtree
    stack.push_back({i + 1, UINT32_MAX});
  }
}

QueryOrder parse_query_order(const std::string& s) {
  if (s == "spatial") return QueryOrder::kSpatial;
  if (s == "input") return QueryOrder::kInput;
  throw InvalidArgument("unknown query order '" + s + "' (expected spatial or input)");
}

const char* to_string(QueryOrder o) { return o == QueryOrder::kSpatial ? "spatial" : "input"; }

uint32_t PointIndex::locate(const Vec3& q) const {
  const KdNode* nodes = tree_.nodes.data();
  const float* qa = axes(q);
  uint32_t i = 0;
  while (!nodes[i].is_leaf()) i = qa[nodes[i].axis] < nodes[i].split ? i + 1 : nodes[i].right();
  return nodes[i].count();
}

namespace {
// k = 1: depth-first with the incremental box distance (Arya & Mount), near child first; the
// per-axis offsets live in one array, changed in place and restored, as nanoflann does.
struct NearestOne {
  const KdNode* nodes;
  const Vec3* pts;
  const uint32_t* ids;
  Vec3 q;
  float best = kInfF;
  uint32_t best_id = UINT32_MAX;
  float off[3] = {0, 0, 0};

  void leaf(const KdNode& l) {
    for (uint32_t j = l.first(), e = l.first() + l.count(); j < e; ++j) {
      float d2 = distance2(q, pts[j]);
      // (distance, index) order: an equal distance wins only with a lower index.
      if (d2 < best || (d2 == best && ids[j] < best_id)) best = d2, best_id = ids[j];
    }
  }
  void search(uint32_t i, float rd) {
    while (!nodes[i].is_leaf()) {
      const KdNode& nd = nodes[i];
      const int a = int(nd.axis);
      const float diff = axes(q)[a] - nd.split;
      const uint32_t near_child = diff < 0 ? i + 1 : nd.right();
      const uint32_t far_child = diff < 0 ? nd.right() : i + 1;
      const float old = off[a];
      const float far_rd = rd - old * old + diff * diff;
      search(near_child, rd);
      if (far_rd * kBoundSlack > best) return;
      off[a] = diff;
      rd = far_rd;
      i = far_child;  // the far child as a loop step: no recursion for the last branch
      if (nodes[i].is_leaf()) {
        leaf(nodes[i]);
        off[a] = old;
        return;
      }
      search(i, rd);
      off[a] = old;
      return;
    }
    leaf(nodes[i]);
  }
};
}  // namespace

size_t PointIndex::knn(const Vec3& q, int k, Neighbor* out) const {
  if (k < 1 || k > kMaxK) throw InvalidArgument("knn: k = " + std::to_string(k) + " outside [1, 64]");
  if (k == 1) {
    if (pts_.size() == 0) return 0;
    NearestOne s{search_.data(), pts_.data(), tree_.prim_indices.data(), q};
    s.search(0, 0.0f);
    out[0] = {s.best, s.best_id};
    return 1;
  }
  KBest best{out, k};
  traverse(
      q, [&] { return best.worst(); },
      [&](float d2, uint32_t id) {
        if (d2 <= best.worst()) best.offer(d2, id);
      });
  return size_t(best.n);
}

// Depth-first traversal with the incremental box distance (Arya & Mount): near children first,
// far children on an explicit stack with their box distance; a subtree is skipped when its box
// distance exceeds bound() (re-read at every step, so a shrinking k-th distance prunes more).
// leaf(d2, id) sees every point of every visited leaf.
template <class Bound, class Leaf>
void PointIndex::traverse(const Vec3& q, Bound&& bound, Leaf&& leaf) const {
  const KdNode* nodes = search_.data();
  const uint32_t* ids = tree_.prim_indices.data();
  struct Item {
    uint32_t node;
    float rd;
    float off[3];
  };
  Item stack[128];  // depth <= 126 (checked in the constructor): at most one far child per level
  int top = 0;
  stack[top++] = {0, 0.0f, {0, 0, 0}};
  while (top > 0) {
    Item it = stack[--top];
    if (it.rd * kBoundSlack > bound()) continue;
    uint32_t i = it.node;
    while (!nodes[i].is_leaf()) {
      const KdNode& nd = nodes[i];
      int a = int(nd.axis);
      float diff = axes(q)[a] - nd.split;
      uint32_t near_child = diff < 0 ? i + 1 : nd.right();
      uint32_t far_child = diff < 0 ? nd.right() : i + 1;
      float rd = it.rd - it.off[a] * it.off[a] + diff * diff;
      if (rd * kBoundSlack <= bound()) {
        Item f = it;
        f.node = far_child;
        f.rd = rd;
        f.off[a] = diff;
        stack[top++] = f;
      }
      i = near_child;
    }
    const KdNode& l = nodes[i];
    for (uint32_t j = l.first(), e = l.first() + l.count(); j < e; ++j) leaf(distance2(q, pts_[j]), ids[j]);
  }
}

template <class Visit>
void PointIndex::radius_visit(const Vec3& q, float r2, Visit&& visit) const {
  traverse(
      q, [r2] { return r2; },
      [&](float d2, uint32_t id) {
        if (d2 <= r2) visit(d2, id);
      });
}

size_t PointIndex::radius_count(const Vec3& q, float r) const {
  size_t n = 0;
  radius_visit(q, r * r, [&](float, uint32_t) { ++n; });
  return n;
}

void PointIndex::radius_search(const Vec3& q, float r, std::vector<Neighbor>& out) const {
  out.clear();
  radius_visit(q, r * r, [&](float d2, uint32_t id) { out.push_back({d2, id}); });
  std::sort(out.begin(), out.end());
}

namespace {
// The 10 low bits of x moved to every third bit (bit i to bit 3i).
inline uint32_t spread_bits10(uint32_t x) {
  x &= 0x3ffu;
  x = (x | (x << 16)) & 0x030000ffu;
  x = (x | (x << 8)) & 0x0300f00fu;
  x = (x | (x << 4)) & 0x030c30c3u;
  x = (x | (x << 2)) & 0x09249249u;
  return x;
}
}  // namespace

std::vector<uint32_t> spatial_order(const std::vector<Vec3>& qs, const Bounds& box) {
  // 10 bits per axis of the position in the box (clamped; NaN and outside points go to a face),
  // interleaved into a 30-bit Morton code (x highest); keys (code << 32 | index) sorted by two
  // stable counting passes over the code's 15-bit halves (LSD radix), so equal codes keep index
  // order (faster here than three 10-bit passes over codes read through the index array). Both
  // passes run on the threads (stable_scatter); the keys are unique, so the order is the same for
  // any number of chunks.
  if (qs.size() > UINT32_MAX) throw InvalidArgument("spatial_order: more than 2^32 - 1 queries");
  Vec3 scale = box.is_empty() ? Vec3(0.0f) : 1024.0f / glm::max(box.extent(), Vec3(1e-30f));
  const size_t n = qs.size();
  constexpr uint32_t kDigits = 1u << 15;
  const size_t chunks = std::max<size_t>(1, std::min<size_t>(size_t(thread_count()), n >> 15));
  std::vector<uint64_t> key(n), tmp(n);
  parallel_for(n, size_t(1) << 15, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      uint32_t x[3];
      for (int a = 0; a < 3; ++a) {
        float u = (qs[i][a] - box.lo[a]) * scale[a];
        x[a] = uint32_t(std::min(1023.0f, std::max(0.0f, u)));  // max(0, NaN) is 0
      }
      const uint32_t code = (spread_bits10(x[0]) << 2) | (spread_bits10(x[1]) << 1) | spread_bits10(x[2]);
      key[i] = (uint64_t(code) << 32) | i;
    }
  });
  stable_scatter(
      n, kDigits, chunks, [&](size_t i) { return uint32_t(key[i] >> 32) & (kDigits - 1); },
      [&](size_t i, size_t to) { tmp[to] = key[i]; });
  stable_scatter(
      n, kDigits, chunks, [&](size_t i) { return uint32_t(tmp[i] >> 47) & (kDigits - 1); },
      [&](size_t i, size_t to) { key[to] = tmp[i]; });
  std::vector<uint32_t> order(n);
  parallel_for(n, size_t(1) << 15, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) order[i] = uint32_t(key[i]);
  });
  return order;
}

namespace {
// Runs fn(i, query i) for every query, threaded. With QueryOrder::kSpatial and a batch large enough
// to gain from it, in the queries' spatial order (neighbouring queries touch the same nodes and
// points, which then come from the cache: docs/results/bench_nn.md times both orders);
// with kInput as given. Results go to index i either way.
template <class Fn>
void for_each_query(const std::vector<Vec3>& qs, const Bounds& box, QueryOrder order_kind, Fn fn) {
  constexpr size_t kSortFrom = 4096;
  if (order_kind == QueryOrder::kInput || qs.size() < kSortFrom || qs.size() > UINT32_MAX) {
    parallel_for(qs.size(), kGrain, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) fn(i, qs[i]);
    });
    return;
  }
  std::vector<uint32_t> order = spatial_order(qs, box);
  // Each thread gathers its own queries once, in order: the searches then read them in sequence.
  parallel_for(qs.size(), kGrain, [&](size_t b, size_t e) {
    std::vector<Vec3> sorted(e - b);
    for (size_t j = b; j < e; ++j) sorted[j - b] = qs[order[j]];
    for (size_t j = b; j < e; ++j) fn(size_t(order[j]), sorted[j - b]);
  });
}
}  // namespace

std::vector<uint32_t> PointIndex::locate_batch(const std::vector<Vec3>& qs, QueryOrder order) const {
  std::vector<uint32_t> out(qs.size());
  for_each_query(qs, tree_.bounds, order, [&](size_t i, const Vec3& q) { out[i] = locate(q); });
  return out;
}

void PointIndex::knn_batch(const std::vector<Vec3>& qs, int k, std::vector<uint32_t>& index, std::vector<float>& dist2,
                           QueryOrder order) const {
  if (k < 1 || k > kMaxK) throw InvalidArgument("knn: k = " + std::to_string(k) + " outside [1, 64]");
  index.assign(qs.size() * size_t(k), UINT32_MAX);
  dist2.assign(qs.size() * size_t(k), kInfF);
  for_each_query(qs, tree_.bounds, order, [&](size_t i, const Vec3& q) {
    Neighbor nb[kMaxK];
    size_t n = knn(q, k, nb);
    for (size_t j = 0; j < n; ++j) {
      index[i * size_t(k) + j] = nb[j].index;
      dist2[i * size_t(k) + j] = nb[j].dist2;
    }
  });
}

std::vector<uint32_t> PointIndex::radius_count_batch(const std::vector<Vec3>& qs, float r, QueryOrder order) const {
  std::vector<uint32_t> out(qs.size());
  for_each_query(qs, tree_.bounds, order, [&](size_t i, const Vec3& q) { out[i] = uint32_t(radius_count(q, r)); });
  return out;
}

size_t brute_force_knn(const std::vector<Vec3>& points, const Vec3& q, int k, Neighbor* out) {
  if (k < 1 || k > kMaxK) throw InvalidArgument("knn: k = " + std::to_string(k) + " outside [1, 64]");
  KBest best{out, k};
  for (size_t i = 0; i < points.size(); ++i) best.offer(distance2(q, points[i]), uint32_t(i));
  return size_t(best.n);
}

size_t brute_force_radius_count(const std::vector<Vec3>& points, const Vec3& q, float r) {
  float r2 = r * r;
  size_t n = 0;
  for (const Vec3& p : points) n += distance2(q, p) <= r2;
  return n;
}

}  // namespace nkd
