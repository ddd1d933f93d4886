// SPDX-License-Identifier: MIT
// Oracle: exact recursive minimisation of Eq. 4 with branch-and-bound.
// solve(node, k, budget) returns the exact minimum when it is below `budget`; otherwise it may
// stop early and report "not below budget" (inexact), which lets the caller drop the candidate.
#include "nkd/kdtree/build_oracle.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <thread>
#include <unordered_map>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"

namespace nkd {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct Choice {
  int axis = -1;  // -1: leaf
  float pos = 0;
};

struct Result {
  double cost = 0;
  bool exact = true;
  Choice choice;
};

struct Key {
  float box[6];
  int k;
  bool operator==(const Key& o) const { return k == o.k && std::memcmp(box, o.box, sizeof box) == 0; }
};
struct KeyHash {
  size_t operator()(const Key& key) const {
    uint64_t h = 1469598103934665603ull ^ uint64_t(key.k);
    const unsigned char* p = reinterpret_cast<const unsigned char*>(key.box);
    for (size_t i = 0; i < sizeof key.box; ++i) h = (h ^ p[i]) * 1099511628211ull;
    return size_t(h);
  }
};
struct MemoEntry {
  Result r;
  double budget;  // for inexact entries: the true minimum is >= budget
};

struct Candidate {
  int axis;
  float pos;
  uint32_t nl, nr;
  double cost1;  // cost with leaf children (depth 1)
};

class Oracle {
 public:
  Oracle(const std::vector<Vec3>& pts, const CostModel& cm, const OracleOptions& opt) : p_(pts), cm_(cm), opt_(opt) {}

  Result solve(const std::vector<uint32_t>& ids, const Bounds& box, int k, double budget) {
    ++evaluated_;
    size_t n = ids.size();
    double leaf = leaf_cost(ids, box);
    if (k == 0 || n == 0) return {leaf, true, {}};
    Key key = make_key(box, k);
    if (auto it = memo_.find(key); it != memo_.end()) {
      const MemoEntry& e = it->second;
      if (e.r.exact || budget <= e.budget) {
        ++hits_;
        return e.r;
      }
    }
    std::vector<Candidate> cands = ordered_candidates(ids, box, k);
    Result best = search(ids, box, k, budget, cands, 0, 1);
    // Below budget the result is exact; otherwise only "the minimum is >= budget" is known.
    if (best.cost >= budget) best.exact = false;
    remember(key, best, budget);
    return best;
  }

  // Candidates of a node, best-first by the one-level cost for k > 1 (good splits first tighten
  // the bound sooner).
  std::vector<Candidate> ordered_candidates(const std::vector<uint32_t>& ids, const Bounds& box, int k) const {
    std::vector<Candidate> cands = candidates(ids, box);
    if (k > 1)
      std::stable_sort(cands.begin(), cands.end(),
                       [](const Candidate& a, const Candidate& b) { return a.cost1 < b.cost1; });
    return cands;
  }

  // Minimum over the leaf and the candidates cands[first], cands[first + stride], ...; a candidate
  // replaces the best only when strictly cheaper, so the first minimum in order wins. `winner` gets
  // the index of the winning candidate (-1: the leaf).
  Result search(const std::vector<uint32_t>& ids, const Bounds& box, int k, double budget,
                const std::vector<Candidate>& cands, size_t first, size_t stride, long* winner = nullptr) {
    // complete: a node with candidates must split (the neural builder's complete tops).
    const bool must_split = opt_.complete && k > 0 && !ids.empty() && first < cands.size();
    double leaf = must_split ? kInf : leaf_cost(ids, box);
    Result best{leaf, true, {}};
    if (winner) *winner = -1;
    double target = std::min(leaf, budget);
    if (k == 1) {
      for (size_t i = first; i < cands.size(); i += stride) {
        const Candidate& c = cands[i];
        if (c.cost1 < best.cost) {
          best = {c.cost1, true, {c.axis, c.pos}};
          if (winner) *winner = long(i);
        }
      }
    } else {
      double m = cm_.measure(box);
      const double ct = cm_.params.cost_traversal;
      std::vector<uint32_t> l, r;
      // Lower bound of any subtree over n > 0 primitives: a leaf costs ci n (linear term) or at
      // least min(ci scale n, a ct) (expansion term, leaf_term.h), anything else at least ct for
      // its root; and 0 for an empty node.
      const LeafTerm& lt = cm_.params.leaf;
      auto lower = [&](uint32_t cnt) {
        if (lt.linear()) return std::min(cm_.leaf_cost(double(cnt)), ct);
        return cnt == 0 ? 0.0 : std::min({cm_.params.cost_intersect * lt.scale * cnt, lt.a * ct, ct});
      };
      for (size_t i = first; i < cands.size(); i += stride) {
        const Candidate& c = cands[i];
        if (ct >= target) break;  // children cost >= 0, so nothing later can win either
        double wl = measure_ratio(cm_.measure(box.left_of(c.axis, c.pos)), m);
        double wr = measure_ratio(cm_.measure(box.right_of(c.axis, c.pos)), m);
        double lb_l = lower(c.nl), lb_r = lower(c.nr);
        if (ct + wl * lb_l + wr * lb_r >= target) continue;
        split(ids, c.axis, c.pos, l, r);
        Result rl = solve(l, box.left_of(c.axis, c.pos), k - 1, wl > 0 ? (target - ct - wr * lb_r) / wl : kInf);
        if (!rl.exact || ct + wl * rl.cost + wr * lb_r >= target) continue;
        Result rr = solve(r, box.right_of(c.axis, c.pos), k - 1, wr > 0 ? (target - ct - wl * rl.cost) / wr : kInf);
        if (!rr.exact) continue;
        double total = ct + wl * rl.cost + wr * rr.cost;
        if (total < best.cost) {
          best = {total, true, {c.axis, c.pos}};
          if (winner) *winner = long(i);
          target = std::min(best.cost, budget);
        }
      }
    }
    return best;
  }

  // Builds the tree by re-solving each chosen child exactly (the memo answers most of it).
  void emit(const std::vector<uint32_t>& ids, const Bounds& box, int k, const Result& r, KdTree& t) {
    if (r.choice.axis < 0) {
      KdNode leaf;
      leaf.a = uint32_t(t.prim_indices.size());
      leaf.b = uint32_t(ids.size());
      t.prim_indices.insert(t.prim_indices.end(), ids.begin(), ids.end());
      t.nodes.push_back(leaf);
      return;
    }
    size_t self = t.nodes.size();
    KdNode inner;
    inner.axis = uint32_t(r.choice.axis);
    inner.split = r.choice.pos;
    t.nodes.push_back(inner);
    std::vector<uint32_t> l, rr;
    split(ids, r.choice.axis, r.choice.pos, l, rr);
    Bounds lb = box.left_of(r.choice.axis, r.choice.pos), rb = box.right_of(r.choice.axis, r.choice.pos);
    emit(l, lb, k - 1, solve(l, lb, k - 1, kInf), t);
    t.nodes[self].a = uint32_t(t.nodes.size());
    emit(rr, rb, k - 1, solve(rr, rb, k - 1, kInf), t);
  }

  uint64_t evaluated_ = 0, hits_ = 0;

 private:
  // The top leaf term of a node (the linear term needs no tight box).
  double leaf_cost(const std::vector<uint32_t>& ids, const Bounds& box) const {
    if (cm_.params.leaf.linear()) return cm_.leaf_cost(double(ids.size()));
    Bounds tight;
    for (uint32_t id : ids) tight.grow(p_[id]);
    return cm_.top_leaf_cost(double(ids.size()), box, tight);
  }

  // Cost of splitting at every plane (sorted) of axis a into two leaves priced by the expansion
  // term, each with the tight box of its side (prefix and suffix bounds along the axis).
  std::vector<double> expansion_costs1(const std::vector<uint32_t>& ids, const Bounds& box, int a,
                                       const std::vector<float>& v, const std::vector<float>& planes) const {
    std::vector<uint32_t> sorted(ids);
    std::stable_sort(sorted.begin(), sorted.end(), [&](uint32_t x, uint32_t y) { return p_[x][a] < p_[y][a]; });
    const size_t n = sorted.size();
    std::vector<Bounds> pre(n + 1), suf(n + 1);
    for (size_t i = 0; i < n; ++i) pre[i + 1] = pre[i], pre[i + 1].grow(p_[sorted[i]]);
    for (size_t i = n; i-- > 0;) suf[i] = suf[i + 1], suf[i].grow(p_[sorted[i]]);
    const double m = cm_.measure(box);
    std::vector<double> out;
    for (float s : planes) {
      const size_t nl = size_t(std::lower_bound(v.begin(), v.end(), s) - v.begin());
      const Bounds l = box.left_of(a, s), r = box.right_of(a, s);
      out.push_back(cm_.params.cost_traversal +
                    measure_ratio(cm_.measure(l), m) * cm_.top_leaf_cost(double(nl), l, pre[nl]) +
                    measure_ratio(cm_.measure(r), m) * cm_.top_leaf_cost(double(n - nl), r, suf[nl]));
    }
    return out;
  }

  static Key make_key(const Bounds& b, int k) { return Key{{b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z}, k}; }
  void remember(const Key& key, const Result& r, double budget) {
    auto it = memo_.find(key);
    if (it != memo_.end()) {
      if (!it->second.r.exact) it->second = {r, budget};
      return;
    }
    if (memo_.size() < opt_.memo_limit) memo_.emplace(key, MemoEntry{r, budget});
  }

  void split(const std::vector<uint32_t>& ids, int axis, float pos, std::vector<uint32_t>& l,
             std::vector<uint32_t>& r) const {
    l.clear();
    r.clear();
    for (uint32_t id : ids) (p_[id][axis] < pos ? l : r).push_back(id);
  }

  // Candidate planes of one node with their counts and one-level costs.
  std::vector<Candidate> candidates(const std::vector<uint32_t>& ids, const Bounds& box) const {
    std::vector<Candidate> out;
    double m = cm_.measure(box);
    size_t n = ids.size();
    std::vector<float> v(n);
    for (int a = 0; a < 3; ++a) {
      for (size_t i = 0; i < n; ++i) v[i] = p_[ids[i]][a];
      std::sort(v.begin(), v.end());
      std::vector<float> planes;
      // The greedy split of this axis: exact sweep over both sides of every coordinate.
      float gpos = 0;
      double gcost = kInf;
      for (size_t i = 0; i < n;) {
        size_t j = i;
        while (j < n && v[j] == v[i]) ++j;
        for (auto [s, nl] : {std::pair<float, size_t>{v[i], i}, {std::nextafter(v[i], INFINITY), j}}) {
          if (!(s > box.lo[a] && s < box.hi[a])) continue;
          if (opt_.exhaustive) planes.push_back(s);
          double c = cm_.split_cost(box, m, a, s, double(nl), double(n - nl));
          if (c < gcost) gcost = c, gpos = s;
        }
        i = j;
      }
      if (gcost < kInf) planes.push_back(gpos);
      if (!opt_.exhaustive) {
        double lo = box.lo[a], e = double(box.hi[a]) - lo;
        for (int j = 1; j < opt_.bins && e > 0; ++j) {
          float s = float(lo + e * j / opt_.bins);
          if (s > box.lo[a] && s < box.hi[a]) planes.push_back(s);
        }
      }
      std::sort(planes.begin(), planes.end());
      planes.erase(std::unique(planes.begin(), planes.end()), planes.end());
      std::vector<double> exp1;
      if (!cm_.params.leaf.linear()) exp1 = expansion_costs1(ids, box, a, v, planes);
      for (size_t q = 0; q < planes.size(); ++q) {
        const float s = planes[q];
        size_t nl = size_t(std::lower_bound(v.begin(), v.end(), s) - v.begin());
        out.push_back({a, s, uint32_t(nl), uint32_t(n - nl),
                       exp1.empty() ? cm_.split_cost(box, m, a, s, double(nl), double(n - nl)) : exp1[q]});
      }
    }
    return out;
  }

  const std::vector<Vec3>& p_;
  const CostModel& cm_;
  const OracleOptions& opt_;
  std::unordered_map<Key, MemoEntry, KeyHash> memo_;
};

}  // namespace

OracleResult build_oracle(const std::vector<Vec3>& points, const Bounds& box, const CostModel& cm,
                          const OracleOptions& opt) {
  if (opt.depth < 0 || opt.depth > 8)
    throw InvalidArgument("oracle: depth " + std::to_string(opt.depth) + " outside [0, 8]");
  if (!opt.exhaustive && (opt.bins < 2 || opt.bins > 256))
    throw InvalidArgument("oracle: bins " + std::to_string(opt.bins) + " outside [2, 256]");
  Timer timer;
  std::vector<uint32_t> ids(points.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  OracleResult out;
  // The root's candidates are dealt round-robin to one oracle per thread, each with its own memo
  // and bound, so the work split never depends on timing; the merge keeps the cheapest, and on
  // equal cost the earliest in candidate order, exactly as one sequential search would.
  size_t threads = size_t(std::max(1, thread_count()));
  std::vector<std::unique_ptr<Oracle>> oracles;
  for (size_t t = 0; t < threads; ++t) oracles.push_back(std::make_unique<Oracle>(points, cm, opt));
  std::vector<Candidate> cands = oracles[0]->ordered_candidates(ids, box, std::max(1, opt.depth));
  std::vector<Result> part(threads);
  std::vector<long> winner(threads, -1);
  if (opt.depth == 0 || ids.empty()) {
    part[0] = oracles[0]->solve(ids, box, opt.depth, kInf);
    threads = 1;
  } else {
    parallel_for(threads, 1, [&](size_t b, size_t e) {
      for (size_t t = b; t < e; ++t)
        part[t] = oracles[t]->search(ids, box, opt.depth, kInf, cands, t, threads, &winner[t]);
    });
  }
  size_t w = 0;
  for (size_t t = 1; t < threads; ++t)
    if (part[t].cost < part[w].cost || (part[t].cost == part[w].cost && winner[t] < winner[w])) w = t;
  Result r = part[w];
  Oracle& o = *oracles[w];
  out.tree.bounds = box;
  out.tree.kind = PrimKind::kPoints;
  o.emit(ids, box, opt.depth, r, out.tree);
  out.cost = r.cost;
  out.ms = timer.ms();
  for (const auto& x : oracles) out.nodes_evaluated += x->evaluated_, out.memo_hits += x->hits_;
  return out;
}

}  // namespace nkd
