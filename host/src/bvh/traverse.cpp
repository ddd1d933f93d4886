// SPDX-License-Identifier: MIT
#include "nkd/bvh/traverse.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <string>
#if defined(__SSE2__)
#include <emmintrin.h>
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif
#endif

#include "nkd/core/parallel.h"

namespace nkd {
namespace {

// Box tests widen the exit distance by 1 + 2 gamma(3) (pbrt's conservative slab test), so
// rounding never loses a box the ray touches (flat boxes of axis-aligned triangles included).
constexpr float kExitScale = 1.0f + 2.0f * (3.0f * 0x1.0p-24f) / (1.0f - 3.0f * 0x1.0p-24f);
constexpr int kStackSize = 256;
// Boxes are culled against the nearest hit so far widened by 2^-16 relative: a triangle hit at
// (nearly) the same distance as the current best is still tested, whatever the rounding of its
// box's entry distance. Exact ties then go to the smaller index in every tree alike, so the
// hybrid and the baseline BVHs return the same hit (coplanar duplicates in CAD and game levels).
constexpr float kCullScale = 1.0f + 0x1.0p-16f;

struct RaySetup {
  Vec3 org, inv;
  int neg[3];  // 1 where the direction is negative: the near slab is the box's hi side
  // Per axis, where a node's near and far slab planes start among its box floats (lo_x, hi_x,
  // lo_y, ... in fours): picking them by the direction's sign replaces a min and a max per axis.
  int near_at[3], far_at[3];
  explicit RaySetup(const Ray& r) : org(r.org) {
    for (int a = 0; a < 3; ++a) {
      float d = r.dir[a];
      // A zero component becomes a tiny one of the same sign: the slab is then (-)infinitely far.
      if (std::fabs(d) < 1e-30f) d = std::copysign(1e-30f, d);
      inv[a] = 1.0f / d;
      neg[a] = inv[a] < 0.0f;
      near_at[a] = 8 * a + 4 * neg[a];
      far_at[a] = 8 * a + 4 * (1 - neg[a]);
    }
  }
};
static_assert(offsetof(BvhNode, hi_x) == 16 && offsetof(BvhNode, lo_y) == 32 && offsetof(BvhNode, hi_z) == 80,
              "the box floats of a node are lo_x, hi_x, lo_y, hi_y, lo_z, hi_z in fours");

// Entry distances of the four slots of n (+inf where the ray misses the box within [tnear, tfar],
// and for empty slots, whose all +inf boxes no ray enters). One aligned load per axis and side.
inline void box_entries(const BvhNode& n, const RaySetup& s, float tnear, float tfar, float t[4]) {
#if defined(__SSE2__)
  // The near and far planes by the direction's signs: the same values min and max of both would
  // give (for a negative direction the hi plane is met first), with two fewer operations per axis.
  const float* box = n.lo_x;
  const __m128 ox = _mm_set1_ps(s.org.x), oy = _mm_set1_ps(s.org.y), oz = _mm_set1_ps(s.org.z);
  const __m128 ix = _mm_set1_ps(s.inv.x), iy = _mm_set1_ps(s.inv.y), iz = _mm_set1_ps(s.inv.z);
  const __m128 nx = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + s.near_at[0]), ox), ix);
  const __m128 fx = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + s.far_at[0]), ox), ix);
  const __m128 ny = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + s.near_at[1]), oy), iy);
  const __m128 fy = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + s.far_at[1]), oy), iy);
  const __m128 nz = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + s.near_at[2]), oz), iz);
  const __m128 fz = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + s.far_at[2]), oz), iz);
  const __m128 near = _mm_max_ps(_mm_max_ps(nx, ny), _mm_max_ps(nz, _mm_set1_ps(tnear)));
  const __m128 far =
      _mm_mul_ps(_mm_min_ps(_mm_min_ps(fx, fy), _mm_min_ps(fz, _mm_set1_ps(tfar))), _mm_set1_ps(kExitScale));
  const __m128 hit = _mm_cmple_ps(near, far);
  _mm_storeu_ps(
      t, _mm_or_ps(_mm_and_ps(hit, near), _mm_andnot_ps(hit, _mm_set1_ps(std::numeric_limits<float>::infinity()))));
#else
  for (int c = 0; c < 4; ++c) {
    float ax = (n.lo_x[c] - s.org.x) * s.inv.x, bx = (n.hi_x[c] - s.org.x) * s.inv.x;
    float ay = (n.lo_y[c] - s.org.y) * s.inv.y, by = (n.hi_y[c] - s.org.y) * s.inv.y;
    float az = (n.lo_z[c] - s.org.z) * s.inv.z, bz = (n.hi_z[c] - s.org.z) * s.inv.z;
    float lo = std::max(std::max(std::min(ax, bx), std::min(ay, by)), std::max(std::min(az, bz), tnear));
    float hi = std::min(std::min(std::max(ax, bx), std::max(ay, by)), std::min(std::max(az, bz), tfar)) * kExitScale;
    t[c] = lo <= hi ? lo : std::numeric_limits<float>::infinity();
  }
#endif
}

inline float root_entry(const Bounds& b, const RaySetup& s, float tnear, float tfar) {
  float t0 = tnear, t1 = tfar;
  for (int a = 0; a < 3; ++a) {
    float n = ((s.neg[a] ? b.hi[a] : b.lo[a]) - s.org[a]) * s.inv[a];
    float f = ((s.neg[a] ? b.lo[a] : b.hi[a]) - s.org[a]) * s.inv[a];
    t0 = std::max(t0, n);
    t1 = std::min(t1, f);
  }
  return t0 <= t1 * kExitScale ? t0 : std::numeric_limits<float>::infinity();
}

#if defined(__SSE2__)
// The stages the 4-wide tests share (plain and fused). inside4: lanes whose ray passes inside the
// triangle (u, v >= 0, u + v <= |den|, den != 0).
inline __m128 inside4(__m128 den, __m128 abs_den, __m128 u, __m128 v) {
  const __m128 zero = _mm_setzero_ps();
  const __m128 ok = _mm_and_ps(_mm_cmpneq_ps(den, zero), _mm_and_ps(_mm_cmpge_ps(u, zero), _mm_cmpge_ps(v, zero)));
  return _mm_and_ps(ok, _mm_cmple_ps(_mm_add_ps(u, v), abs_den));
}

// accept_hits4: those lanes' scaled distances tt against (tnear, hit.t], then the hit update lane
// by lane exactly as accept_hit does. Returns whether any lane was hit in that range.
inline bool accept_hits4(const PackedTriangle4& g, __m128 ok, __m128 tt, __m128 abs_den, __m128 u, __m128 v,
                         float tnear, Hit& hit) {
  // A conservative filter on the far end; the exact decision is on t below (as accept_hit).
  ok = _mm_and_ps(ok, _mm_and_ps(_mm_cmplt_ps(_mm_mul_ps(abs_den, _mm_set1_ps(tnear)), tt),
                                 _mm_cmple_ps(tt, _mm_mul_ps(abs_den, _mm_set1_ps(hit.t * kCullScale)))));
  const int mask = _mm_movemask_ps(ok);
  if (!mask) return false;
  alignas(16) float t4[4], ad[4], u4[4], v4[4];
  _mm_store_ps(t4, _mm_div_ps(tt, abs_den));
  _mm_store_ps(ad, abs_den);
  _mm_store_ps(u4, u);
  _mm_store_ps(v4, v);
  bool any = false;
  for (int k = 0; k < 4; ++k) {
    if (!(mask & (1 << k))) continue;
    const float t = t4[k];
    if (!(t <= hit.t)) continue;
    any = true;
    if (t == hit.t && g.id[k] >= hit.tri) continue;
    const float inv = 1.0f / ad[k];
    hit.t = t;
    hit.tri = g.id[k];
    hit.u = u4[k] * inv;
    hit.v = v4[k] * inv;
  }
  return any;
}
#endif

// Four triangles at once: the same operations in the same order as intersect_triangle (so the
// same bits), on four lanes. Returns whether any was hit in (tnear, hit.t].
inline bool intersect_triangles4(const PackedTriangle4& g, const Vec3& org, const Vec3& dir, float tnear, Hit& hit) {
#if defined(__SSE2__)
  auto ld = [](const float* p) { return _mm_load_ps(p); };
  const __m128 dx = _mm_set1_ps(dir.x), dy = _mm_set1_ps(dir.y), dz = _mm_set1_ps(dir.z);
  const __m128 cx = _mm_sub_ps(ld(g.v0[0]), _mm_set1_ps(org.x));
  const __m128 cy = _mm_sub_ps(ld(g.v0[1]), _mm_set1_ps(org.y));
  const __m128 cz = _mm_sub_ps(ld(g.v0[2]), _mm_set1_ps(org.z));
  // r = cross(c, dir)
  const __m128 rx = _mm_sub_ps(_mm_mul_ps(cy, dz), _mm_mul_ps(dy, cz));
  const __m128 ry = _mm_sub_ps(_mm_mul_ps(cz, dx), _mm_mul_ps(dz, cx));
  const __m128 rz = _mm_sub_ps(_mm_mul_ps(cx, dy), _mm_mul_ps(dx, cy));
  auto dot = [](__m128 ax, __m128 ay, __m128 az, __m128 bx, __m128 by, __m128 bz) {
    return _mm_add_ps(_mm_add_ps(_mm_mul_ps(ax, bx), _mm_mul_ps(ay, by)), _mm_mul_ps(az, bz));
  };
  const __m128 nx = ld(g.ng[0]), ny = ld(g.ng[1]), nz = ld(g.ng[2]);
  const __m128 den = dot(nx, ny, nz, dx, dy, dz);
  const __m128 sign_bit = _mm_set1_ps(-0.0f);
  const __m128 abs_den = _mm_andnot_ps(sign_bit, den);
  const __m128 sgn = _mm_or_ps(_mm_and_ps(den, sign_bit), _mm_set1_ps(1.0f));  // -1 for den < 0, else 1
  const __m128 u = _mm_mul_ps(dot(rx, ry, rz, ld(g.e2[0]), ld(g.e2[1]), ld(g.e2[2])), sgn);
  const __m128 v = _mm_mul_ps(dot(rx, ry, rz, ld(g.e1[0]), ld(g.e1[1]), ld(g.e1[2])), sgn);
  const __m128 inside = inside4(den, abs_den, u, v);
  if (!_mm_movemask_ps(inside)) return false;
  return accept_hits4(g, inside, _mm_mul_ps(dot(nx, ny, nz, cx, cy, cz), sgn), abs_den, u, v, tnear, hit);
#else
  bool any = false;
  for (int k = 0; k < 4; ++k) {
    if (g.id[k] == Hit::kMiss) continue;
    PackedTriangle p;
    for (int a = 0; a < 3; ++a) p.v0[a] = g.v0[a][k], p.e1[a] = g.e1[a][k], p.e2[a] = g.e2[a][k], p.ng[a] = g.ng[a][k];
    p.id = g.id[k];
    any = intersect_triangle(p, org, dir, tnear, hit) || any;
  }
  return any;
#endif
}

#if defined(__x86_64__) && defined(__GNUC__)
#define NKD_HAVE_FMA_PATH 1
// The same test with fused multiply-adds, for CPUs that have them (chosen at run time, fma_path()):
// each difference of products in the cross product, and each dot product, rounds once per fused
// step instead of twice, which keeps long rays (|c| and |dir| ~ 1e6) from cancelling into wrong
// hits (tests/bvh/test_pathological.cpp). The scalar and the 4-wide versions fuse the same
// operations in the same order, so they give the same bits.
#define NKD_FMA __attribute__((target("fma")))
NKD_FMA inline float dot_fma(float ax, float ay, float az, float bx, float by, float bz) {
  return std::fma(az, bz, std::fma(ay, by, ax * bx));
}
NKD_FMA inline __m128 dot4_fma(__m128 ax, __m128 ay, __m128 az, __m128 bx, __m128 by, __m128 bz) {
  return _mm_fmadd_ps(az, bz, _mm_fmadd_ps(ay, by, _mm_mul_ps(ax, bx)));
}

NKD_FMA bool intersect_triangle_fma(const PackedTriangle& tri, const Vec3& org, const Vec3& dir, float tnear,
                                    Hit& hit) {
  const float cx = tri.v0.x - org.x, cy = tri.v0.y - org.y, cz = tri.v0.z - org.z;
  const float rx = std::fma(cy, dir.z, -(dir.y * cz)), ry = std::fma(cz, dir.x, -(dir.z * cx)),
              rz = std::fma(cx, dir.y, -(dir.x * cy));
  const float den = dot_fma(tri.ng.x, tri.ng.y, tri.ng.z, dir.x, dir.y, dir.z);
  const float abs_den = std::fabs(den), sgn = den < 0.0f ? -1.0f : 1.0f;
  const float u = dot_fma(rx, ry, rz, tri.e2.x, tri.e2.y, tri.e2.z) * sgn;
  const float v = dot_fma(rx, ry, rz, tri.e1.x, tri.e1.y, tri.e1.z) * sgn;
  if (!(den != 0.0f && u >= 0.0f && v >= 0.0f && u + v <= abs_den)) return false;
  return accept_hit(dot_fma(tri.ng.x, tri.ng.y, tri.ng.z, cx, cy, cz) * sgn, abs_den, u, v, tnear, tri.id, hit);
}

NKD_FMA bool intersect_triangles4_fma(const PackedTriangle4& g, const Vec3& org, const Vec3& dir, float tnear,
                                      Hit& hit) {
  auto ld = [](const float* p) { return _mm_load_ps(p); };
  const __m128 dx = _mm_set1_ps(dir.x), dy = _mm_set1_ps(dir.y), dz = _mm_set1_ps(dir.z);
  const __m128 cx = _mm_sub_ps(ld(g.v0[0]), _mm_set1_ps(org.x));
  const __m128 cy = _mm_sub_ps(ld(g.v0[1]), _mm_set1_ps(org.y));
  const __m128 cz = _mm_sub_ps(ld(g.v0[2]), _mm_set1_ps(org.z));
  // r = cross(c, dir), each component a*b - (c*d) with one fused rounding
  const __m128 rx = _mm_fmsub_ps(cy, dz, _mm_mul_ps(dy, cz));
  const __m128 ry = _mm_fmsub_ps(cz, dx, _mm_mul_ps(dz, cx));
  const __m128 rz = _mm_fmsub_ps(cx, dy, _mm_mul_ps(dx, cy));
  const __m128 nx = ld(g.ng[0]), ny = ld(g.ng[1]), nz = ld(g.ng[2]);
  const __m128 den = dot4_fma(nx, ny, nz, dx, dy, dz);
  const __m128 sign_bit = _mm_set1_ps(-0.0f);
  const __m128 abs_den = _mm_andnot_ps(sign_bit, den);
  const __m128 sgn = _mm_or_ps(_mm_and_ps(den, sign_bit), _mm_set1_ps(1.0f));
  const __m128 u = _mm_mul_ps(dot4_fma(rx, ry, rz, ld(g.e2[0]), ld(g.e2[1]), ld(g.e2[2])), sgn);
  const __m128 v = _mm_mul_ps(dot4_fma(rx, ry, rz, ld(g.e1[0]), ld(g.e1[1]), ld(g.e1[2])), sgn);
  const __m128 inside = inside4(den, abs_den, u, v);
  if (!_mm_movemask_ps(inside)) return false;
  return accept_hits4(g, inside, _mm_mul_ps(dot4_fma(nx, ny, nz, cx, cy, cz), sgn), abs_den, u, v, tnear, hit);
}
#undef NKD_FMA
#endif

// The leaf test of one group: fused or not, chosen per tracer.
template <bool kFma>
inline bool leaf_test(const PackedTriangle4& g, const Vec3& org, const Vec3& dir, float tnear, Hit& hit) {
#ifdef NKD_HAVE_FMA_PATH
  if constexpr (kFma) return intersect_triangles4_fma(g, org, dir, tnear, hit);
#endif
  return intersect_triangles4(g, org, dir, tnear, hit);
}

// Whether the fused test runs here: the CPU has FMA and NKD_NO_FMA is not set (tests force
// both paths). Read once, by fma_path().
bool fma_path_default() {
#ifdef NKD_HAVE_FMA_PATH
  const char* off = std::getenv("NKD_NO_FMA");
  return !(off && *off && std::string(off) != "0") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

}  // namespace

PackedTriangle pack_triangle(const Mesh& mesh, uint32_t tri) {
  Vec3 v0 = mesh.vertex(tri, 0), v1 = mesh.vertex(tri, 1), v2 = mesh.vertex(tri, 2);
  PackedTriangle p;
  p.v0 = v0;
  p.e1 = v0 - v1;
  p.e2 = v2 - v0;
  p.ng = glm::cross(p.e2, p.e1);
  p.id = tri;
  return p;
}

bool fma_path() {
  static const bool on = fma_path_default();
  return on;
}

Hit intersect_brute_force(const Mesh& mesh, const Ray& ray) {
  Hit hit;
  hit.t = ray.tfar;
  const bool fused = fma_path();
  for (size_t i = 0; i < mesh.triangle_count(); ++i) {
#ifdef NKD_HAVE_FMA_PATH
    if (fused) {
      intersect_triangle_fma(pack_triangle(mesh, uint32_t(i)), ray.org, ray.dir, ray.tnear, hit);
      continue;
    }
#endif
    (void)fused;
    intersect_triangle(pack_triangle(mesh, uint32_t(i)), ray.org, ray.dir, ray.tnear, hit);
  }
  if (!hit.hit()) hit = Hit();
  return hit;
}

BvhTracer::BvhTracer(const Bvh& bvh, const Mesh& mesh)
    : bvh_(bvh), group_(bvh.prim_indices.size(), 0), fma_(fma_path()) {
  std::vector<BvhRef> leaves;
  if (bvh.root.is_leaf()) leaves.push_back(bvh.root);
  for (const BvhNode& n : bvh.nodes)
    for (int c = 0; c < BvhNode::kWidth; ++c)
      if (n.ref(c).is_leaf()) leaves.push_back(n.ref(c));
  std::vector<uint32_t> first(leaves.size() + 1, 0);
  for (size_t k = 0; k < leaves.size(); ++k) first[k + 1] = first[k] + (leaves[k].count + 3) / 4;
  PackedTriangle4 unused{};
  for (uint32_t& id : unused.id) id = Hit::kMiss;
  tris4_.assign(first.back(), unused);
  parallel_for(leaves.size(), 1 << 10, [&](size_t b, size_t e) {
    for (size_t k = b; k < e; ++k) {
      group_[leaves[k].index] = first[k];
      for (uint32_t j = 0; j < leaves[k].count; ++j) {
        PackedTriangle p = pack_triangle(mesh, bvh.prim_indices[leaves[k].index + j]);
        PackedTriangle4& g = tris4_[first[k] + j / 4];
        int lane = int(j % 4);
        for (int a = 0; a < 3; ++a) {
          g.v0[a][lane] = p.v0[a];
          g.e1[a][lane] = p.e1[a];
          g.e2[a][lane] = p.e2[a];
          g.ng[a][lane] = p.ng[a];
        }
        g.id[lane] = p.id;
      }
    }
  });
}

template <bool kAny, bool kFma>
Hit BvhTracer::traverse(const Ray& ray, TraversalStats* stats) const {
  Hit hit;
  hit.t = ray.tfar;
  uint64_t n_nodes = 0, n_leaves = 0, n_tris = 0;
  const RaySetup s(ray);
  struct Entry {  // plain (no member initialisers): the stack is not cleared per ray
    uint32_t index, count;
    float t;
  };
  Entry stack[kStackSize];
  int sp = 0;
  const float inf = std::numeric_limits<float>::infinity();
  // Rays with a NaN or infinite origin or direction, or no direction, hit nothing (and must not
  // traverse: the empty slots' +inf boxes keep out only finite rays).
  bool valid = glm::dot(ray.dir, ray.dir) > 0.0f && !(ray.tnear > ray.tfar);
  for (int a = 0; a < 3; ++a) valid = valid && std::isfinite(ray.org[a]) && std::isfinite(ray.dir[a]);
  float t_root = valid ? root_entry(bvh_.bounds, s, ray.tnear, ray.tfar) : inf;
  bool any = false;
  BvhRef cur = bvh_.root;
  bool have = t_root != inf;
  while (have) {
    if (cur.is_leaf()) {
      ++n_leaves;
      n_tris += cur.count;
      const PackedTriangle4* g = tris4_.data() + group_[cur.index];
      for (uint32_t k = 0, groups = (cur.count + 3) / 4; k < groups; ++k)
        if (leaf_test<kFma>(g[k], ray.org, ray.dir, ray.tnear, hit) && kAny) {
          any = true;
          break;
        }
      if (kAny && any) break;
    } else {
      ++n_nodes;
      const BvhNode& n = bvh_.nodes[cur.index];
      float t[4];
      box_entries(n, s, ray.tnear, hit.t * kCullScale, t);
      // Visit order: by entry distance, the nearest next, the rest on the stack. For the cells of
      // a k-d node (kind kKd: they do not overlap) that is their order along the ray, so a hit in
      // a near cell culls the far ones when they are popped: the early stop of §6.4. Ordering
      // k-d nodes by the direction's signs instead (exact too) was slower on hybrid primary rays
      // here: the branch on the node kind mispredicts where a ray leaves the top.
      int order[4], m = 0;
      for (int c = 0; c < 4; ++c)
        if (t[c] != inf) {
          int k = m++;
          for (; k > 0 && t[order[k - 1]] > t[c]; --k) order[k] = order[k - 1];
          order[k] = c;
        }
      if (m > 0) {
        for (int k = m - 1; k > 0; --k) stack[sp++] = {n.child[order[k]], n.count[order[k]], t[order[k]]};
        cur = n.ref(order[0]);
        continue;
      }
    }
    // Next from the stack, skipping subtrees whose box starts beyond the nearest hit so far.
    have = false;
    while (sp > 0) {
      const Entry& e = stack[--sp];
      if (e.t > hit.t * kCullScale) continue;
      cur = {e.index, e.count};
      have = true;
      break;
    }
  }
  if (stats) {
    stats->rays += 1;
    stats->nodes += n_nodes;
    stats->leaves += n_leaves;
    stats->triangles += n_tris;
  }
  if (kAny) {
    Hit h;
    if (any) h.tri = 0, h.t = 0;  // only "occluded" is meaningful
    return h;
  }
  if (!hit.hit()) hit = Hit();
  return hit;
}

Hit BvhTracer::intersect(const Ray& ray, TraversalStats* stats) const {
  return fma_ ? traverse<false, true>(ray, stats) : traverse<false, false>(ray, stats);
}

bool BvhTracer::occluded(const Ray& ray, TraversalStats* stats) const {
  return (fma_ ? traverse<true, true>(ray, stats) : traverse<true, false>(ray, stats)).hit();
}

void BvhTracer::intersect(const std::vector<Ray>& rays, std::vector<Hit>& hits, int threads) const {
  hits.resize(rays.size());
  parallel_for_dynamic(
      rays.size(), 1024,
      [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i)
          hits[i] = fma_ ? traverse<false, true>(rays[i], nullptr) : traverse<false, false>(rays[i], nullptr);
      },
      threads);
}

void BvhTracer::occluded(const std::vector<Ray>& rays, std::vector<uint8_t>& out, int threads) const {
  out.resize(rays.size());
  parallel_for_dynamic(
      rays.size(), 1024,
      [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i)
          out[i] = (fma_ ? traverse<true, true>(rays[i], nullptr) : traverse<true, false>(rays[i], nullptr)).hit();
      },
      threads);
}

}  // namespace nkd
