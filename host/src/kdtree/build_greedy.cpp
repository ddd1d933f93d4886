// SPDX-License-Identifier: MIT
// Greedy k-d builders. See build_greedy.h for the candidate sets; every builder scores a candidate
// with CostModel::split_cost and keeps the first strictly cheaper one in the order
// (axis 0..2, position ascending, v before nextafter(v)), so exact builders agree bit for bit.
#include "nkd/kdtree/build_greedy.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <utility>

#include "nkd/core/buffer.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/geometry/clip.h"
#include "nkd/kdtree/build_svh.h"

namespace nkd {
namespace {

constexpr size_t kForkMin = 1 << 15;  // fork subtrees larger than this onto another thread
constexpr int kMaxBins = 256;         // binned search: most bins per axis

// std::nextafter(v, +inf) without the library call, for the finite values the builders see (inputs
// are validated; NaN and +inf are returned as they are).
inline float next_up(float v) {
  if (!(v < INFINITY)) return v;
  if (v == 0.0f) return std::numeric_limits<float>::denorm_min();  // from either zero
  uint32_t u;
  std::memcpy(&u, &v, 4);
  u += (u >> 31) ? uint32_t(-1) : 1u;  // away from zero above it, towards zero below
  std::memcpy(&v, &u, 4);
  return v;
}

// Keeps the cheapest candidate; ties keep the earlier one.
struct BestSplit {
  const Bounds& box;
  const CostModel& cm;
  SplitChoice best;
  AxisSplitCost axis_cost[3];
  BestSplit(const Bounds& b, const CostModel& c)
      : box(b), cm(c), axis_cost{AxisSplitCost(c, b, 0), AxisSplitCost(c, b, 1), AxisSplitCost(c, b, 2)} {}
  void offer(int axis, float pos, size_t nl, size_t nr) {
    // Only planes strictly inside the box make progress.
    if (!(pos > box.lo[axis] && pos < box.hi[axis])) return;
    double c = axis_cost[axis](pos, double(nl), double(nr));
    if (!best.valid() || c < best.cost) best = {axis, pos, c, uint32_t(nl), uint32_t(nr)};
  }
  // Merges a per-axis result found separately (same tie rule: earlier axis wins ties).
  void merge(const SplitChoice& s) {
    if (s.valid() && (!best.valid() || s.cost < best.cost)) best = s;
  }
};

void check_options(const GreedyOptions& opt) {
  if (opt.max_depth < 0) throw InvalidArgument("greedy builder: negative max_depth " + std::to_string(opt.max_depth));
  if (opt.search != SplitSearch::kExact && (opt.bins < 2 || opt.bins > kMaxBins))
    throw InvalidArgument("greedy builder: bins " + std::to_string(opt.bins) + " outside [2, 256]");
  if (!(opt.count_scale >= 1) || !std::isfinite(opt.count_scale))
    throw InvalidArgument("greedy builder: count_scale " + std::to_string(opt.count_scale) + " below 1 or not finite");
}

bool stop_here(const GreedyOptions& opt, const CostModel& cm, size_t n, int depth) {
  if (depth >= opt.max_depth || n == 0) return true;
  if (!opt.complete && n <= opt.min_leaf) return true;
  (void)cm;
  return false;
}

bool split_pays(const GreedyOptions& opt, const CostModel& cm, const SplitChoice& s, size_t n) {
  if (!s.valid()) return false;
  if (opt.complete || !opt.cost_termination) return true;
  return s.cost < cm.leaf_cost(double(n));
}

KdNode make_leaf(size_t first, size_t count) {
  KdNode l;
  l.a = uint32_t(first);
  l.b = uint32_t(count);
  return l;
}

KdNode make_inner(int axis, float pos) {
  KdNode n;
  n.axis = uint32_t(axis);
  n.split = pos;
  return n;
}

// Appends a subtree built elsewhere, shifting its node and primitive indices.
void append_subtree(std::vector<KdNode>& nodes, const std::vector<KdNode>& sub, size_t prim_offset) {
  uint32_t off = uint32_t(nodes.size());
  for (KdNode n : sub) {
    if (n.is_leaf())
      n.a += uint32_t(prim_offset);
    else
      n.a += off;
    nodes.push_back(n);
  }
}

// Where a subtree is written: its nodes, and for list builders the primitive references.
struct TreeOut {
  std::vector<KdNode>& nodes;
  std::vector<uint32_t>* prims;
};

// Builds the two children of out.nodes[self] in pre-order. The left child is written straight
// into `out`; the right one follows it there directly when the left one is finished by the time it
// starts (always, when nothing forks), and otherwise goes to separate vectors spliced in after the
// join. The layout is the same either way; only forked levels copy.
template <class Left, class Right>
void build_children(bool fork, TreeOut out, size_t self, const Left& left, const Right& right) {
  if (!fork) {  // the layout fork_join gives when nothing forks, without its std::function wrappers
    left(out);
    out.nodes[self].a = uint32_t(out.nodes.size());
    right(out);
    return;
  }
  std::atomic<bool> left_done{false};
  bool direct = false;
  std::vector<KdNode> rn;
  std::vector<uint32_t> rp;
  fork_join(
      fork,
      [&] {
        left(out);
        left_done.store(true, std::memory_order_release);
      },
      [&] {
        if (left_done.load(std::memory_order_acquire)) {
          direct = true;
          out.nodes[self].a = uint32_t(out.nodes.size());
          right(out);
        } else {
          right(TreeOut{rn, out.prims ? &rp : nullptr});
        }
      });
  if (direct) return;
  out.nodes[self].a = uint32_t(out.nodes.size());
  append_subtree(out.nodes, rn, out.prims ? out.prims->size() : 0);
  if (out.prims) out.prims->insert(out.prims->end(), rp.begin(), rp.end());
}

// The recursion the in-place point builders share: leaf tests, the builder's best split, its
// partition of [b, e) (returning the first right index), then both children (build_children).
template <class Builder>
void build_range(Builder& self, const GreedyOptions& opt, const CostModel& cm, size_t b, size_t e, const Bounds& box,
                 int depth, std::vector<KdNode>& nodes) {
  const size_t n = e - b;
  if (stop_here(opt, cm, n, depth)) {
    nodes.push_back(make_leaf(b, n));
    return;
  }
  SplitChoice s = self.best_split(b, e, box);
  if (!split_pays(opt, cm, s, n)) {
    nodes.push_back(make_leaf(b, n));
    return;
  }
  const size_t m = self.partition(b, e, s);
  const size_t at = nodes.size();
  nodes.push_back(make_inner(s.axis, s.pos));
  const Bounds lb = box.left_of(s.axis, s.pos), rb = box.right_of(s.axis, s.pos);
  build_children(
      n > kForkMin, TreeOut{nodes, nullptr}, at,
      [&](TreeOut o) { build_range(self, opt, cm, b, m, lb, depth + 1, o.nodes); },
      [&](TreeOut o) { build_range(self, opt, cm, m, e, rb, depth + 1, o.nodes); });
}

// Bin boundaries of one axis of a box: s_j = float(lo + step * j), j = 1..bins-1 (non-decreasing;
// those not strictly inside the box are never offered), and the bin of a coordinate,
// bin(x) = #{j : s_j <= x}, exact against the float boundaries. Boundaries are computed on demand.
struct AxisBins {
  double l = 0, step = 0, scale = 0;
  double slack = 1;  // in bin units: how far float rounding can move a boundary or a coordinate
  size_t k = 0;      // boundaries: bins - 1, or 0 for a flat axis
  AxisBins(const Bounds& box, int a, int bins) : l(box.lo[a]) {
    double e = double(box.hi[a]) - l;
    if (!(e > 0)) return;
    step = e / bins;
    scale = bins / e;
    k = size_t(bins - 1);
    // Two float ulps of the largest magnitude in the box, in bins (a deep node far from the
    // origin can have bins narrower than an ulp: then every lookup takes the exact path).
    slack = (std::abs(l) + e) * 0x1.0p-22 * scale + 1e-9;
  }
  float bound(size_t j) const { return float(l + step * double(j)); }
  size_t bin_of(float x) const {
    const double t = (double(x) - l) * scale;
    // Clearly inside an inner bin: no boundary can round across x, so the estimate is exact.
    if (t >= slack && t < double(k) - slack) {
      double f = t - std::floor(t);
      if (f >= slack && f <= 1 - slack) return size_t(t);
    }
    // Otherwise correct the estimate against the float boundaries so the count is exact.
    long g = std::clamp(long(t), 0l, long(k));
    while (g > 0 && bound(size_t(g)) > x) --g;
    while (size_t(g) < k && bound(size_t(g) + 1) <= x) ++g;
    return size_t(g);
  }
};

// Offers the boundaries of one axis given per-bin counts of lower (cmin) and upper (cmax) bounds.
// Between boundaries where no count changes the cost is linear in the position, so only the ends
// of each such run can be the first strict minimum; the others are skipped.
void offer_bins(BestSplit& best, int a, const AxisBins& ab, const uint32_t* cmin, const uint32_t* cmax, size_t n) {
  size_t nl = 0, nr = n;
  for (size_t j = 1; j <= ab.k; ++j) {
    bool changes = cmin[j - 1] || cmax[j - 1];
    nl += cmin[j - 1];
    nr -= cmax[j - 1];
    bool run_ends = j == ab.k || cmin[j] || cmax[j];
    if (changes || run_ends || j == 1) best.offer(a, ab.bound(j), nl, nr);
  }
}

// offer_bins for points (cmin = cmax = count) visiting only the occupied bins, found from a bit
// mask: the same offers in the same order (j = 1, j = c and c + 1 for every occupied bin c, j = k),
// in O(occupied) instead of O(bins); most nodes of a deep tree hold a handful of points.
// With `scale` != 1 the counts are of a sample of n of `total` points: each offer scales them.
void offer_bins_occupied(BestSplit& best, int a, const AxisBins& ab, const uint32_t* count, const uint64_t* occupied,
                         size_t n, double scale = 1.0, size_t total = 0) {
  size_t nl = 0, last = 0;  // boundaries offered so far are <= last
  auto offer = [&](size_t j) {
    if (j <= last || j > ab.k) return;
    const size_t all = scale == 1.0 ? n : total;
    const size_t l = scale == 1.0 ? nl : std::min(total, size_t(double(nl) * scale + 0.5));
    best.offer(a, ab.bound(j), l, all - l);
    last = j;
  };
  for (size_t w = 0; w * 64 <= ab.k; ++w)
    for (uint64_t bits = occupied[w]; bits; bits &= bits - 1) {
      size_t c = w * 64 + size_t(__builtin_ctzll(bits));
      if (c >= 1) offer(1);  // bins 1..c-1 are empty, so nl is also the count below boundary 1
      offer(c);              // nl counts the bins below c
      nl += count[c];
      offer(c + 1);
    }
  offer(1);
  offer(ab.k);
}

// ---------------------------------------------------------------------------------------------
// Binned point builder, in place: one histogram pass over the node's points for all three axes,
// then an in-place partition. O(n) per node, no per-node allocation beyond the histograms.
class BinnedPointBuilder {
 public:
  template <class B>
  friend void build_range(B&, const GreedyOptions&, const CostModel&, size_t, size_t, const Bounds&, int,
                          std::vector<KdNode>&);

  BinnedPointBuilder(const std::vector<Vec3>& pts, const CostModel& cm, const GreedyOptions& opt)
      : p_(pts), cm_(cm), opt_(opt) {}

  KdTree run(const std::vector<uint32_t>& ids, const Bounds& box) {
    size_t n = ids.size();
    e_.resize(n);
    for (size_t i = 0; i < n; ++i) e_[i] = {p_[ids[i]], ids[i]};
    KdTree t;
    t.bounds = box;
    t.kind = PrimKind::kPoints;
    t.nodes.reserve(2 * n + 1);
    build(0, n, box, 0, t.nodes);
    t.prim_indices.resize(n);
    for (size_t i = 0; i < n; ++i) t.prim_indices[i] = e_[i].id;
    return t;
  }

 private:
  struct Entry {
    Vec3 p;
    uint32_t id;
  };

  SplitChoice best_split(size_t b, size_t e, const Bounds& box) const {
    BestSplit best(box, cm_);
    size_t n = e - b;
    const AxisBins ab[3] = {AxisBins(box, 0, opt_.bins), AxisBins(box, 1, opt_.bins), AxisBins(box, 2, opt_.bins)};
    uint32_t count[3][kMaxBins];
    uint64_t occupied[3][kMaxBins / 64] = {};
    for (int a = 0; a < 3; ++a) std::fill(count[a], count[a] + ab[a].k + 1, 0u);
    for (size_t i = b; i < e; ++i)
      for (int a = 0; a < 3; ++a)
        if (ab[a].k) {
          size_t g = ab[a].bin_of(e_[i].p[a]);
          ++count[a][g];
          occupied[a][g >> 6] |= uint64_t(1) << (g & 63);
        }
    for (int a = 0; a < 3; ++a)
      if (ab[a].k) offer_bins_occupied(best, a, ab[a], count[a], occupied[a], n);
    return best.best;
  }

  // In-place partition of [b, e) at the split; returns the first right index.
  size_t partition(size_t b, size_t e, const SplitChoice& s) {
    const int a = s.axis;
    const float pos = s.pos;
    Entry* mid = std::partition(e_.data() + b, e_.data() + e, [&](const Entry& x) { return x.p[a] < pos; });
    size_t m = size_t(mid - e_.data());
    NKD_CHECK(m - b == s.nl) << "binned partition mismatch";
    return m;
  }

  void build(size_t b, size_t e, const Bounds& box, int depth, std::vector<KdNode>& nodes) {
    build_range(*this, opt_, cm_, b, e, box, depth, nodes);
  }

  const std::vector<Vec3>& p_;
  const CostModel& cm_;
  const GreedyOptions& opt_;
  std::vector<Entry> e_;
};

// ---------------------------------------------------------------------------------------------
// A fast build's working set over a range of points: two record buffers (uninitialised, huge
// pages where offered: nkd/core/buffer.h), the first holding the points, and where each point's id
// goes in leaf order. The per-leaf expansion shares one for all its leaves, each on its own range.
struct FastBuffers {
  FastBuffers(PointRecords points, uint32_t* ids_out) : out(ids_out) {
    rec[1] = PointRecords(points.size());
    rec[0] = std::move(points);
  }
  PointRecords rec[2];
  uint32_t* out;
};

// Record i = (points[ids[i]], ids[i]) for i in [0, n), on every thread.
PointRecords gather_records(const std::vector<Vec3>& points, const uint32_t* ids, size_t n) {
  PointRecords out(n);
  PointRecord* rec = out.data();
  parallel_for(n, size_t(1) << 15, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      const Vec3& q = points[ids[i]];
      rec[i] = {{q.x, q.y, q.z}, ids[i]};
    }
  });
  return out;
}

// Fast point builder (SplitSearch::kFast): each point as one 16-byte record (x, y, z, id),
// ping-ponged between two buffers level by level (a node's points sit in one buffer, its children's
// in the other), so a partition moves a point with one load and one store. Each node is binned over
// the tight bounds of its own points (computed, four lanes at a time, after its parent's
// partition), with the two empty-space cuts at those bounds offered exactly. A node of more than
// kSampleAbove points bins a strided sample of about kSampleTarget of them (counts scaled); the
// partition that follows is exact. Nodes below kAllAxesAbove points bin their widest axis only. No
// per-node allocation; subtrees fork as in the other builders.
class FastPointBuilder {
 public:
  static constexpr size_t kSampleAbove = 1 << 15;
  static constexpr size_t kSampleTarget = 1 << 13;
  static constexpr size_t kAllAxesAbove = 1 << 16;

  FastPointBuilder(const CostModel& cm, const GreedyOptions& opt, FastBuffers& buf)
      : cm_(cm), opt_(opt), buf_{buf.rec[0].data(), buf.rec[1].data()}, out_(buf.out) {}

  // The whole build over ids: a tree whose references are ids in leaf order.
  static KdTree run(const std::vector<Vec3>& pts, const std::vector<uint32_t>& ids, const Bounds& box,
                    const CostModel& cm, const GreedyOptions& opt) {
    KdTree t;
    t.bounds = box;
    t.kind = PrimKind::kPoints;
    resize_huge(t.prim_indices, ids.size());
    FastBuffers buf(gather_records(pts, ids.data(), ids.size()), t.prim_indices.data());
    t.nodes = FastPointBuilder(cm, opt, buf).build_range(0, ids.size(), box);
    return t;
  }

  // The subtree over records [b, e) of buffer 0 in `box`; its leaves reference [b, e) of the ids
  // written to buf.out.
  std::vector<KdNode> build_range(size_t b, size_t e, const Bounds& box) {
    std::vector<KdNode> nodes;
    nodes.reserve((e - b) / std::max<size_t>(1, opt_.min_leaf) * 2 + 16);
    build(b, e, box, tight_bounds(buf_[0], b, e), 0, 0, nodes);
    return nodes;
  }

 private:
  using Rec = PointRecord;
  // Four float lanes (GCC and Clang vector extensions: SSE on x86, NEON on ARM, scalar elsewhere).
  typedef float F4 __attribute__((vector_size(16)));

  // Tight bounds of records [b, e): lanes 0-2 of a min and a max over whole records (lane 3, the
  // id's bits, is ignored), two accumulators for independent chains. No NaN here: inputs are
  // validated, and v < m ? v : m is then the exact minimum.
  static Bounds tight_bounds(const Rec* s, size_t b, size_t e) {
    const F4 inf = {INFINITY, INFINITY, INFINITY, INFINITY};
    F4 lo0 = inf, lo1 = inf, hi0 = -inf, hi1 = -inf;
    auto load = [&](size_t i) {
      F4 v;
      std::memcpy(&v, &s[i], sizeof v);
      return v;
    };
    size_t i = b;
    for (; i + 2 <= e; i += 2) {
      const F4 v0 = load(i), v1 = load(i + 1);
      lo0 = v0 < lo0 ? v0 : lo0, hi0 = v0 > hi0 ? v0 : hi0;
      lo1 = v1 < lo1 ? v1 : lo1, hi1 = v1 > hi1 ? v1 : hi1;
    }
    if (i < e) {
      const F4 v0 = load(i);
      lo0 = v0 < lo0 ? v0 : lo0, hi0 = v0 > hi0 ? v0 : hi0;
    }
    lo0 = lo1 < lo0 ? lo1 : lo0, hi0 = hi1 > hi0 ? hi1 : hi0;
    Bounds t;
    for (int a = 0; a < 3; ++a) t.lo[a] = lo0[a], t.hi[a] = hi0[a];
    return t;
  }

  SplitChoice best_split(size_t b, size_t e, const Bounds& box, const Bounds& tight, int src) const {
    BestSplit best(box, cm_);
    const size_t n = e - b;
    const size_t stride = n > kSampleAbove ? n / kSampleTarget : 1;
    const size_t ns = (n + stride - 1) / stride;
    const double scale = double(n) / double(ns);
    const Rec* s = buf_[src];
    // Below kAllAxesAbove points only the widest axis of the tight bounds is binned (every axis
    // keeps its two empty-space cuts): a third of the binning work there, at final VVH costs close
    // to the exact sweeps' (docs/results/build_speed.md has the measurement).
    int widest = 0;
    for (int a = 1; a < 3; ++a)
      if (tight.hi[a] - tight.lo[a] > tight.hi[widest] - tight.lo[widest]) widest = a;
    // Fewer bins than points/2 resolve nothing more; a few bins remain for tiny nodes.
    const int bins = std::clamp(int(std::min<size_t>(n / 2, size_t(opt_.bins))), 4, std::max(4, opt_.bins));
    for (int a = 0; a < 3; ++a) {
      const float lo = tight.lo[a], hi = tight.hi[a];
      best.offer(a, lo, 0, n);  // empty space below the points: every point goes right
      const AxisBins ab(tight, a, bins);
      if (ab.k && (double(n) * opt_.count_scale >= double(kAllAxesAbove) || a == widest)) {
        // Two interleaved histograms: consecutive points of a partitioned range often share a
        // bin, and one array would serialise those increments through memory.
        uint32_t count[2][kMaxBins];
        uint64_t occupied[kMaxBins / 64] = {};
        std::fill(count[0], count[0] + ab.k + 1, 0u);
        std::fill(count[1], count[1] + ab.k + 1, 0u);
        // The bin in float arithmetic, not exact against the float boundaries (bin_of): a count off
        // by a point near a boundary moves a candidate's estimated cost, never the partition.
        const float l = float(ab.l), sc = float(ab.scale), top = float(ab.k);
        // Clamped by selects (maxss, minss) and converted as a 32-bit int: no branch per point.
        auto bin = [&](float x) {
          float t = (x - l) * sc;
          t = t > 0.0f ? t : 0.0f;
          t = t < top ? t : top;
          return size_t(int(t));
        };
        size_t i = b;
        for (; i + stride < e; i += 2 * stride) ++count[0][bin(s[i].c[a])], ++count[1][bin(s[i + stride].c[a])];
        if (i < e) ++count[0][bin(s[i].c[a])];
        for (size_t g = 0; g <= ab.k; ++g) {
          count[0][g] += count[1][g];
          if (count[0][g]) occupied[g >> 6] |= uint64_t(1) << (g & 63);
        }
        offer_bins_occupied(best, a, ab, count[0], occupied, ns, stride > 1 ? scale : 1.0, n);
      }
      best.offer(a, next_up(hi), n, 0);  // empty space above: every point goes left
    }
    return best.best;
  }

  // Partitions [b, e) of buffer src at the split into buffer 1 - src: left part from b up, right
  // part from e down (its order reversed: no counting pass). Returns the first right index.
  // Branch-free: every record is stored at both ends, and only the end it belongs to advances. A
  // store to the other end lands in the unfilled middle [l, r), which a later record of that side
  // overwrites (the middle is empty at the end), so no side's order is disturbed.
  size_t partition(size_t b, size_t e, const SplitChoice& sp, int src) {
    const Rec* s = buf_[src];
    Rec* d = buf_[1 - src];
    const size_t m = sp.axis == 0   ? partition_axis<0>(s, d, b, e, sp.pos)
                     : sp.axis == 1 ? partition_axis<1>(s, d, b, e, sp.pos)
                                    : partition_axis<2>(s, d, b, e, sp.pos);
    return m;
  }
  // The axis as a constant: the key is a load at a fixed offset, the record one 16-byte move.
  template <int A>
  static size_t partition_axis(const Rec* s, Rec* d, size_t b, size_t e, float pos) {
    size_t l = b, r = e;
    for (size_t i = b; i < e; ++i) {
      const size_t left = s[i].c[A] < pos;
      d[l] = s[i];
      d[r - 1] = s[i];
      l += left;
      r -= 1 - left;
    }
    NKD_CHECK(l == r) << "fast partition mismatch";
    return l;
  }

  void leaf(size_t b, size_t e, int src, std::vector<KdNode>& nodes) {
    const Rec* s = buf_[src];
    for (size_t i = b; i < e; ++i) out_[i] = s[i].id;
    nodes.push_back(make_leaf(b, e - b));
  }

  void build(size_t b, size_t e, const Bounds& box, const Bounds& tight, int depth, int src,
             std::vector<KdNode>& nodes) {
    const size_t n = e - b;
    if (stop_here(opt_, cm_, n, depth)) return leaf(b, e, src, nodes);
    BuildProfile* prof = opt_.profile && depth < BuildProfile::kLevels ? opt_.profile : nullptr;
    const auto t0 = prof ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point();
    SplitChoice s = best_split(b, e, box, tight, src);
    const auto t1 = prof ? std::chrono::steady_clock::now() : t0;
    if (prof) {
      prof->nodes[depth] += 1;
      prof->points[depth] += n;
      prof->ns_search[depth] += uint64_t(std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count());
    }
    if (!split_pays(opt_, cm_, s, n)) return leaf(b, e, src, nodes);
    const size_t m = partition(b, e, s, src);
    const int dst = 1 - src;
    const Bounds lt = tight_bounds(buf_[dst], b, m), rt = tight_bounds(buf_[dst], m, e);
    if (prof)
      prof->ns_partition[depth] +=
          uint64_t(std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t1).count());
    const size_t at = nodes.size();
    nodes.push_back(make_inner(s.axis, s.pos));
    const Bounds lb = box.left_of(s.axis, s.pos), rb = box.right_of(s.axis, s.pos);
    build_children(
        n > kForkMin, TreeOut{nodes, nullptr}, at, [&](TreeOut o) { build(b, m, lb, lt, depth + 1, dst, o.nodes); },
        [&](TreeOut o) { build(m, e, rb, rt, depth + 1, dst, o.nodes); });
  }

  const CostModel& cm_;
  const GreedyOptions& opt_;
  Rec* buf_[2];
  uint32_t* out_;  // the ids in leaf order, written at the leaves
};

// ---------------------------------------------------------------------------------------------
// Exact point builder on presorted orders. Each axis keeps (coordinate, id) pairs sorted by
// (coordinate, id), so sweeps read memory sequentially; partitions go through a one-byte side flag
// per id, which stays in cache far better than the points themselves.
class PresortedPointBuilder {
 public:
  template <class B>
  friend void build_range(B&, const GreedyOptions&, const CostModel&, size_t, size_t, const Bounds&, int,
                          std::vector<KdNode>&);

  PresortedPointBuilder(const std::vector<Vec3>& pts, const CostModel& cm, const GreedyOptions& opt)
      : p_(pts), cm_(cm), opt_(opt) {}

  KdTree run(const std::vector<uint32_t>& ids, const Bounds& box) {
    size_t n = ids.size();
    parallel_for(3, 1, [&](size_t a0, size_t a1) {
      for (size_t a = a0; a < a1; ++a) {
        order_[a].resize(n);
        for (size_t i = 0; i < n; ++i) order_[a][i] = {p_[ids[i]][int(a)], ids[i]};
        std::sort(order_[a].begin(), order_[a].end(),
                  [](const Entry& x, const Entry& y) { return x.v < y.v || (x.v == y.v && x.id < y.id); });
        tmp_[a].resize(n);
      }
    });
    uint32_t max_id = 0;
    for (uint32_t id : ids) max_id = std::max(max_id, id);
    left_.assign(n ? size_t(max_id) + 1 : 0, 0);
    KdTree t;
    t.bounds = box;
    t.kind = PrimKind::kPoints;
    build(0, n, box, 0, t.nodes);
    t.prim_indices.resize(n);
    for (size_t i = 0; i < n; ++i) t.prim_indices[i] = order_[0][i].id;
    return t;
  }

 private:
  struct Entry {
    float v;
    uint32_t id;
  };

  SplitChoice best_split_axis(size_t b, size_t e, const Bounds& box, int a) const {
    BestSplit best(box, cm_);
    size_t n = e - b;
    const Entry* o = order_[a].data();
    for (size_t i = b; i < e;) {
      float v = o[i].v;
      size_t j = i + 1;
      while (j < e && o[j].v == v) ++j;
      best.offer(a, v, i - b, n - (i - b));           // the points at v go right
      best.offer(a, next_up(v), j - b, n - (j - b));  // the points at v go left
      i = j;
    }
    return best.best;
  }

  SplitChoice best_split(size_t b, size_t e, const Bounds& box) const {
    SplitChoice per_axis[3];
    // Large nodes sweep their three axes on separate threads; the merge keeps axis order.
    parallel_for(3, e - b > kForkMin ? 1 : 3, [&](size_t a0, size_t a1) {
      for (size_t a = a0; a < a1; ++a) per_axis[a] = best_split_axis(b, e, box, int(a));
    });
    BestSplit best(box, cm_);
    for (const SplitChoice& s : per_axis) best.merge(s);
    return best.best;
  }

  // The split axis' order is already partitioned (a prefix of nl entries); flag its ids, then
  // stable-partition the two other orders by the flags. Returns the first right index.
  size_t partition(size_t b, size_t e, const SplitChoice& s) {
    size_t n = e - b, m = b + s.nl;
    const Entry* so = order_[s.axis].data();
    for (size_t i = b; i < e; ++i) left_[so[i].id] = i < m;
    parallel_for(3, n > kForkMin ? 1 : 3, [&](size_t a0, size_t a1) {
      for (size_t ai = a0; ai < a1; ++ai) {
        if (int(ai) == s.axis) continue;
        Entry* o = order_[ai].data();
        Entry* tmp = tmp_[ai].data();
        size_t l = b, r = m;
        for (size_t i = b; i < e; ++i) {
          if (left_[o[i].id])
            tmp[l++] = o[i];
          else
            tmp[r++] = o[i];
        }
        NKD_CHECK(l == m && r == e) << "partition mismatch";
        std::copy(tmp + b, tmp + e, o + b);
      }
    });
    return m;
  }

  void build(size_t b, size_t e, const Bounds& box, int depth, std::vector<KdNode>& nodes) {
    build_range(*this, opt_, cm_, b, e, box, depth, nodes);
  }

  const std::vector<Vec3>& p_;
  const CostModel& cm_;
  const GreedyOptions& opt_;
  std::vector<Entry> order_[3];
  std::vector<Entry> tmp_[3];
  std::vector<uint8_t> left_;  // per id: goes left at the node being split (disjoint per subtree)
};

// ---------------------------------------------------------------------------------------------
// Generic builder over primitive id lists: triangles (clipped per node), binned points, and the
// per-node-sort exact point path (the slow twin of the presorted builder).
class ListBuilder {
 public:
  ListBuilder(const std::vector<Vec3>* pts, const Mesh* mesh, const CostModel& cm, const GreedyOptions& opt)
      : pts_(pts), mesh_(mesh), cm_(cm), opt_(opt) {}

  KdTree run(std::vector<uint32_t> ids, const Bounds& box) {
    KdTree t;
    t.bounds = box;
    t.kind = mesh_ ? PrimKind::kTriangles : PrimKind::kPoints;
    build(ids, box, 0, t.nodes, t.prim_indices);
    return t;
  }

 private:
  // Per-axis bounds of each primitive inside `box`; triangles that miss the box are dropped.
  void prim_bounds(std::vector<uint32_t>& ids, const Bounds& box, std::vector<float> lo[3],
                   std::vector<float> hi[3]) const {
    for (int a = 0; a < 3; ++a) lo[a].clear(), hi[a].clear(), lo[a].reserve(ids.size()), hi[a].reserve(ids.size());
    size_t out = 0;
    for (size_t k = 0; k < ids.size(); ++k) {
      uint32_t id = ids[k];
      Bounds b;
      if (mesh_) {
        b = clip_triangle_bounds(mesh_->vertex(id, 0), mesh_->vertex(id, 1), mesh_->vertex(id, 2), box);
        if (b.is_empty()) continue;
      } else {
        b.lo = b.hi = (*pts_)[id];
      }
      ids[out++] = id;
      for (int a = 0; a < 3; ++a) lo[a].push_back(b.lo[a]), hi[a].push_back(b.hi[a]);
    }
    ids.resize(out);
  }

  void build(std::vector<uint32_t>& ids, const Bounds& box, int depth, std::vector<KdNode>& nodes,
             std::vector<uint32_t>& prims) {
    std::vector<float> lo[3], hi[3];
    if (mesh_) prim_bounds(ids, box, lo, hi);
    size_t n = ids.size();
    auto leaf = [&] {
      nodes.push_back(make_leaf(prims.size(), n));
      prims.insert(prims.end(), ids.begin(), ids.end());
    };
    if (stop_here(opt_, cm_, n, depth)) return leaf();
    if (!mesh_) prim_bounds(ids, box, lo, hi);
    SplitChoice s = opt_.search != SplitSearch::kExact ? best_split_binned(lo, hi, box, cm_, opt_.bins)
                                                       : best_split_exact(lo, hi, box, cm_);
    if (!split_pays(opt_, cm_, s, n)) return leaf();

    std::vector<uint32_t> left, right;
    left.reserve(s.nl), right.reserve(s.nr);  // the split's own counts (a hint: exact for both searches)
    const std::vector<float>& l = lo[s.axis];
    const std::vector<float>& h = hi[s.axis];
    for (size_t k = 0; k < n; ++k) {
      bool goes_left = l[k] < s.pos;
      bool goes_right = h[k] > s.pos || (l[k] == s.pos && h[k] == s.pos);
      if (goes_left) left.push_back(ids[k]);
      if (goes_right) right.push_back(ids[k]);
    }
    for (int a = 0; a < 3; ++a) std::vector<float>().swap(lo[a]), std::vector<float>().swap(hi[a]);
    std::vector<uint32_t>().swap(ids);

    size_t self = nodes.size();
    nodes.push_back(make_inner(s.axis, s.pos));
    Bounds lb = box.left_of(s.axis, s.pos), rb = box.right_of(s.axis, s.pos);
    build_children(
        n > kForkMin / 4, TreeOut{nodes, &prims}, self,
        [&](TreeOut o) { build(left, lb, depth + 1, o.nodes, *o.prims); },
        [&](TreeOut o) { build(right, rb, depth + 1, o.nodes, *o.prims); });
  }

  const std::vector<Vec3>* pts_;
  const Mesh* mesh_;
  const CostModel& cm_;
  const GreedyOptions& opt_;
};

std::vector<uint32_t> iota_ids(size_t n) {
  std::vector<uint32_t> ids(n);
  std::iota(ids.begin(), ids.end(), 0u);
  return ids;
}

// LSD radix sort of keys[0, n) through tmp (both n long), kPasses digits of kBits bits from the
// lowest; the result is left in keys.
template <int kBits, int kPasses>
void radix_sort_keys(std::vector<uint32_t>& keys, std::vector<uint32_t>& tmp, size_t n) {
  constexpr uint32_t kBuckets = 1u << kBits, kMask = kBuckets - 1;
  uint32_t count[kPasses][kBuckets] = {};
  for (size_t i = 0; i < n; ++i)
    for (int p = 0; p < kPasses; ++p) ++count[p][(keys[i] >> (kBits * p)) & kMask];
  for (int p = 0; p < kPasses; ++p) {
    uint32_t at = 0;
    for (uint32_t& c : count[p]) at += std::exchange(c, at);
    for (size_t i = 0; i < n; ++i) tmp[count[p][(keys[i] >> (kBits * p)) & kMask]++] = keys[i];
    keys.swap(tmp);
  }
}

// Ascending order of finite floats: std::sort below 64 values, above it an LSD radix sort on the
// order-preserving integer image of each float (sign flipped, negatives inverted): four 8-bit
// passes below 4,096 values (small histograms), three 11-bit ones from there. Only the values
// are sorted, so the result is std::sort's but for the order of -0 and +0, which compare equal.
// The per-node sorts of the exact triangle sweep were most of its time after the clip: 0.7-0.8x
// the build time with this (build_speed.md).
void sort_floats(std::vector<float>& v) {
  const size_t n = v.size();
  if (n < 64) {
    std::sort(v.begin(), v.end());
    return;
  }
  // Scratch for the keys: per thread and kept for the small sorts (most of them), the call's own
  // for large ones, so a thread holds no more than 512 KiB of it between builds.
  constexpr size_t kKeep = size_t(1) << 16;
  thread_local std::vector<uint32_t> kept_key, kept_tmp;
  std::vector<uint32_t> own_key, own_tmp;
  std::vector<uint32_t>& key = n <= kKeep ? kept_key : own_key;
  std::vector<uint32_t>& tmp = n <= kKeep ? kept_tmp : own_tmp;
  if (key.size() < n) key.resize(n), tmp.resize(n);
  for (size_t i = 0; i < n; ++i) {
    uint32_t u;
    std::memcpy(&u, &v[i], 4);
    key[i] = u ^ (uint32_t(-int32_t(u >> 31)) | 0x80000000u);
  }
  if (n < 4096)
    radix_sort_keys<8, 4>(key, tmp, n);
  else
    radix_sort_keys<11, 3>(key, tmp, n);
  for (size_t i = 0; i < n; ++i) {
    const uint32_t k = key[i], u = k ^ ((k >> 31) ? 0x80000000u : 0xffffffffu);
    std::memcpy(&v[i], &u, 4);
  }
}

// One axis's sorted mins, maxs and planar values (lo == hi). A split s counts
// nl = #{lo < s}, nr = #{hi > s} + #{lo == hi == s} (the layout's rule, kdtree.h); the
// candidates are the distinct values of mins and maxs, merged (std::merge's order) and each with
// its next float up.
struct AxisEvents {
  std::vector<float> mins, maxs, planar;
  AxisEvents(const std::vector<float>& lo, const std::vector<float>& hi) : mins(lo), maxs(hi) {
    for (size_t i = 0; i < lo.size(); ++i)
      if (lo[i] == hi[i]) planar.push_back(lo[i]);
    sort_floats(mins);
    sort_floats(maxs);
    sort_floats(planar);
  }
};

}  // namespace

void count_sides(const std::vector<float>& lo, const std::vector<float>& hi, float pos, uint32_t& nl, uint32_t& nr) {
  nl = nr = 0;
  for (size_t i = 0; i < lo.size(); ++i) {
    if (lo[i] < pos) ++nl;
    if (hi[i] > pos || (lo[i] == pos && hi[i] == pos)) ++nr;
  }
}

SplitChoice best_split_exact(const std::vector<float> lo[3], const std::vector<float> hi[3], const Bounds& box,
                             const CostModel& cm, int axis_mask) {
  BestSplit best(box, cm);
  for (int a = 0; a < 3; ++a) {
    if (!(axis_mask & (1 << a))) continue;
    AxisEvents ev(lo[a], hi[a]);
    // The candidates v0, up(v0), v1, up(v1), ... never decrease (the values are distinct, so
    // up(v_k) <= v_k+1): one sweep of four cursors counts each, in order (O(n) after the sorts,
    // where a binary search per candidate took most of the build).
    const size_t nmin = ev.mins.size(), nmax = ev.maxs.size(), np = ev.planar.size();
    size_t below = 0, ended = 0, planar_lt = 0, planar_le = 0;  // mins < s, maxs <= s, planar < s, <= s
    auto offer = [&](float s) {
      while (below < nmin && ev.mins[below] < s) ++below;
      while (ended < nmax && ev.maxs[ended] <= s) ++ended;
      while (planar_lt < np && ev.planar[planar_lt] < s) ++planar_lt;
      if (planar_le < planar_lt) planar_le = planar_lt;
      while (planar_le < np && ev.planar[planar_le] <= s) ++planar_le;
      best.offer(a, s, below, nmax - ended + (planar_le - planar_lt));
    };
    // The distinct values of the merge, in order (a min before an equal max, as std::merge and
    // std::unique keep them), without building the merged list.
    bool any = false;
    float last = 0;
    for (size_t i = 0, j = 0; i < nmin || j < nmax;) {
      const float v = j >= nmax || (i < nmin && !(ev.maxs[j] < ev.mins[i])) ? ev.mins[i++] : ev.maxs[j++];
      if (any && v == last) continue;
      any = true, last = v;
      offer(v);
      offer(next_up(v));
    }
  }
  return best.best;
}

SplitChoice best_split_brute_force(const std::vector<float> lo[3], const std::vector<float> hi[3], const Bounds& box,
                                   const CostModel& cm, int axis_mask) {
  BestSplit best(box, cm);
  for (int a = 0; a < 3; ++a) {
    if (!(axis_mask & (1 << a))) continue;
    std::vector<float> vals(lo[a]);
    vals.insert(vals.end(), hi[a].begin(), hi[a].end());
    std::sort(vals.begin(), vals.end());
    vals.erase(std::unique(vals.begin(), vals.end()), vals.end());
    for (float v : vals) {
      for (float s : {v, std::nextafter(v, INFINITY)}) {  // the library's, as a reference for next_up
        uint32_t nl, nr;
        count_sides(lo[a], hi[a], s, nl, nr);
        best.offer(a, s, nl, nr);
      }
    }
  }
  return best.best;
}

SplitChoice best_split_binned(const std::vector<float> lo[3], const std::vector<float> hi[3], const Bounds& box,
                              const CostModel& cm, int bins, int axis_mask) {
  if (bins < 2 || bins > kMaxBins)
    throw InvalidArgument("binned split: bins " + std::to_string(bins) + " outside [2, 256]");
  BestSplit best(box, cm);
  std::vector<uint32_t> cmin, cmax;
  for (int a = 0; a < 3; ++a) {
    if (!(axis_mask & (1 << a))) continue;
    AxisBins ab(box, a, bins);
    size_t k = ab.k;
    if (k == 0) continue;
    // lo < s_j iff bin(lo) < j, hi >= s_j iff bin(hi) >= j.
    cmin.assign(k + 1, 0);
    cmax.assign(k + 1, 0);
    size_t n = lo[a].size();
    for (size_t i = 0; i < n; ++i) {
      ++cmin[ab.bin_of(lo[a][i])];
      ++cmax[ab.bin_of(hi[a][i])];
    }
    offer_bins(best, a, ab, cmin.data(), cmax.data(), n);
  }
  return best.best;
}

const char* to_string(SplitSearch s) {
  switch (s) {
    case SplitSearch::kExact:
      return "exact";
    case SplitSearch::kBinned:
      return "binned";
    case SplitSearch::kFast:
      return "fast";
    case SplitSearch::kSurface:
      return "surface";
  }
  return "?";
}

SplitSearch parse_split_search_name(const std::string& s) {
  for (SplitSearch x : {SplitSearch::kFast, SplitSearch::kExact, SplitSearch::kBinned, SplitSearch::kSurface})
    if (s == to_string(x)) return x;
  throw InvalidArgument("unknown split search '" + s + "' (expected fast, exact, binned or surface)");
}

KdTree build_greedy_points(const std::vector<Vec3>& points, const std::vector<uint32_t>& ids, const Bounds& box,
                           const CostModel& cm, const GreedyOptions& opt) {
  check_options(opt);
  if (opt.search == SplitSearch::kExact && opt.presorted) return PresortedPointBuilder(points, cm, opt).run(ids, box);
  if (opt.search == SplitSearch::kBinned && opt.presorted) return BinnedPointBuilder(points, cm, opt).run(ids, box);
  if (opt.search == SplitSearch::kFast) return FastPointBuilder::run(points, ids, box, cm, opt);
  if (opt.search == SplitSearch::kSurface) {
    SvhOptions s;
    s.min_leaf = opt.min_leaf;
    s.max_depth = opt.max_depth;
    s.radius = opt.surface_radius;
    s.cost_traversal = cm.params.cost_traversal;
    s.cost_intersect = cm.params.cost_intersect;
    return build_svh_points(points, ids, box, s);
  }
  return ListBuilder(&points, nullptr, cm, opt).run(ids, box);
}

KdTree build_greedy_points(const std::vector<Vec3>& points, const CostParams& cost, const GreedyOptions& opt) {
  validate_points(points, "<points>");
  Bounds box = bounds_of(points);
  if (points.empty()) box = Bounds{Vec3(0.0f), Vec3(0.0f)};
  return build_greedy_points(points, iota_ids(points.size()), box, CostModel(cost, box), opt);
}

KdTree build_greedy_triangles(const Mesh& mesh, const std::vector<uint32_t>& ids, const Bounds& box,
                              const CostModel& cm, const GreedyOptions& opt) {
  check_options(opt);
  return ListBuilder(nullptr, &mesh, cm, opt).run(ids, box);
}

KdTree build_greedy_triangles(const Mesh& mesh, const CostParams& cost, const GreedyOptions& opt) {
  Bounds box = mesh.bounds();
  if (mesh.triangles.empty()) box = Bounds{Vec3(0.0f), Vec3(0.0f)};
  return build_greedy_triangles(mesh, iota_ids(mesh.triangle_count()), box, CostModel(cost, box), opt);
}

namespace {
// Splices one subtree per top leaf into the top tree, in pre-order. build_leaf(leaf node, box,
// options) returns the leaf's subtree. Without `in_place` each subtree lists its own references,
// appended in turn; with it (the references every subtree wrote at its leaf's own range of
// *in_place, which becomes the tree's) only the nodes are spliced.
template <class BuildLeaf>
KdTree expand_leaves(const KdTree& top, const GreedyOptions& opt, std::vector<uint32_t>* in_place,
                     BuildLeaf build_leaf) {
  auto boxes = top.node_bounds();
  auto depths = top.node_depths();
  std::vector<size_t> leaves;
  for (size_t i = 0; i < top.nodes.size(); ++i)
    if (top.nodes[i].is_leaf()) leaves.push_back(i);
  // Leaves differ in size by orders of magnitude: threads take them one at a time, largest first,
  // so no large one starts last (the order of the work only; each subtree is the same).
  std::vector<size_t> order(leaves.size());
  std::iota(order.begin(), order.end(), size_t(0));
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t x, size_t y) { return top.nodes[leaves[x]].count() > top.nodes[leaves[y]].count(); });
  std::vector<KdTree> subs(leaves.size());
  parallel_for_dynamic(leaves.size(), 1, [&](size_t b, size_t e) {
    for (size_t j = b; j < e; ++j) {
      const size_t k = order[j];
      GreedyOptions o = opt;
      o.max_depth = std::max(0, opt.max_depth - depths[leaves[k]]);
      subs[k] = build_leaf(top.nodes[leaves[k]], boxes[leaves[k]], o);
    }
  });
  KdTree out;
  out.bounds = top.bounds;
  out.kind = top.kind;
  if (in_place) out.prim_indices = std::move(*in_place);
  // Map old node index -> new index while copying in pre-order; leaves become subtrees.
  std::vector<uint32_t> new_index(top.nodes.size());
  size_t leaf_k = 0;
  for (size_t i = 0; i < top.nodes.size(); ++i) {
    new_index[i] = uint32_t(out.nodes.size());
    if (top.nodes[i].is_leaf()) {
      const KdTree& s = subs[leaf_k++];
      append_subtree(out.nodes, s.nodes, in_place ? 0 : out.prim_indices.size());
      if (!in_place) out.prim_indices.insert(out.prim_indices.end(), s.prim_indices.begin(), s.prim_indices.end());
    } else {
      out.nodes.push_back(top.nodes[i]);
    }
  }
  for (size_t i = 0; i < top.nodes.size(); ++i)
    if (!top.nodes[i].is_leaf()) out.nodes[new_index[i]].a = new_index[top.nodes[i].right()];
  return out;
}

// Whether the leaves' reference ranges follow one another in pre-order and cover every reference
// once (as populate writes them), so each leaf's subtree can be built in its range.
bool leaves_tile(const KdTree& top) {
  size_t at = 0;
  for (const KdNode& n : top.nodes) {
    if (!n.is_leaf()) continue;
    if (n.first() != at) return false;
    at += n.count();
  }
  return at == top.prim_indices.size();
}

// A leaf's references as their own list.
std::vector<uint32_t> leaf_ids(const KdTree& top, const KdNode& l) {
  return std::vector<uint32_t>(top.prim_indices.begin() + l.first(), top.prim_indices.begin() + l.first() + l.count());
}
}  // namespace

KdTree expand_leaves_points(const KdTree& top, const std::vector<Vec3>& points, const CostModel& cm,
                            const GreedyOptions& opt, PointRecords* records) {
  const size_t n = top.prim_indices.size();
  if (opt.search == SplitSearch::kFast && leaves_tile(top)) {
    // One working set for every leaf: the records in the top's order (populate's, or gathered
    // here), each leaf built on its own range, the ids written straight into the tree's references.
    check_options(opt);
    std::vector<uint32_t> ids;
    resize_huge(ids, n);
    FastBuffers buf(
        records && records->size() == n ? std::move(*records) : gather_records(points, top.prim_indices.data(), n),
        ids.data());
    return expand_leaves(top, opt, &ids, [&](const KdNode& l, const Bounds& box, const GreedyOptions& o) {
      KdTree t;
      t.nodes = FastPointBuilder(cm, o, buf).build_range(l.first(), l.first() + l.count(), box);
      return t;
    });
  }
  return expand_leaves(top, opt, nullptr, [&](const KdNode& l, const Bounds& box, const GreedyOptions& o) {
    return build_greedy_points(points, leaf_ids(top, l), box, cm, o);
  });
}

KdTree expand_leaves_triangles(const KdTree& top, const Mesh& mesh, const CostModel& cm, const GreedyOptions& opt) {
  return expand_leaves(top, opt, nullptr, [&](const KdNode& l, const Bounds& box, const GreedyOptions& o) {
    return build_greedy_triangles(mesh, leaf_ids(top, l), box, cm, o);
  });
}

}  // namespace nkd
