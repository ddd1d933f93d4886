// SPDX-License-Identifier: MIT
#include "nkd/bvh/build_embree.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <new>

#include "../geometry/split_sse.h"
#include "embree_device.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/geometry/clip.h"

namespace nkd {
namespace {

// Embree's build-time nodes, allocated with rtcThreadLocalAlloc and freed with the RTCBVH;
// flattened into the project's layout before that.
struct BuildNode {
  bool leaf;
};
struct BuildInner : BuildNode {
  unsigned n;
  Bounds box[BvhNode::kWidth];
  BuildNode* child[BvhNode::kWidth];
};
struct BuildLeaf : BuildNode {
  uint32_t count;
  uint32_t ids[1];  // `count` ids follow
};

// With spatial splits, the build's triangles packed in the order of its references: Embree's
// primID is then an index into these, so a split reads one triangle's three aligned rows in place
// of an index and three vertices scattered over the mesh. Without, primID is the mesh triangle.
struct alignas(16) TriangleRows {
  float v[3][4];  // x, y, z, 0 per vertex: one aligned load each
};
struct Context {
  std::unique_ptr<TriangleRows[]> verts;  // [reference] the triangle's vertices
  std::unique_ptr<uint32_t[]> tri;        // [reference] the mesh triangle
};

void* create_node(RTCThreadLocalAllocator alloc, unsigned int child_count, void*) {
  NKD_CHECK(child_count >= 2 && child_count <= unsigned(BvhNode::kWidth))
      << "Embree asked for " << child_count << " children";
  void* mem = rtcThreadLocalAlloc(alloc, sizeof(BuildInner), 16);
  auto* n = new (mem) BuildInner();
  n->leaf = false;
  n->n = child_count;
  for (auto& c : n->child) c = nullptr;
  return n;
}

void set_children(void* node, void** children, unsigned int count, void*) {
  auto* n = static_cast<BuildInner*>(node);
  for (unsigned i = 0; i < count; ++i) n->child[i] = static_cast<BuildNode*>(children[i]);
}

void set_bounds(void* node, const RTCBounds** bounds, unsigned int count, void*) {
  auto* n = static_cast<BuildInner*>(node);
  for (unsigned i = 0; i < count; ++i) {
    n->box[i].lo = Vec3(bounds[i]->lower_x, bounds[i]->lower_y, bounds[i]->lower_z);
    n->box[i].hi = Vec3(bounds[i]->upper_x, bounds[i]->upper_y, bounds[i]->upper_z);
  }
}

void* create_leaf(RTCThreadLocalAllocator alloc, const RTCBuildPrimitive* prims, size_t count, void* user) {
  void* mem = rtcThreadLocalAlloc(alloc, sizeof(BuildLeaf) + sizeof(uint32_t) * count, 16);
  auto* l = new (mem) BuildLeaf();
  l->leaf = true;
  // Fragments of one triangle split into the same leaf are one reference.
  const Context& ctx = *static_cast<const Context*>(user);
  uint32_t* ids = l->ids;
  for (size_t i = 0; i < count; ++i) ids[i] = ctx.tri ? ctx.tri[prims[i].primID] : prims[i].primID;
  std::sort(ids, ids + count);
  l->count = uint32_t(std::unique(ids, ids + count) - ids);
  return l;
}

// Spatial split of a reference at a plane (clip.h: the way Embree splits its own triangles).
void split_primitive(const RTCBuildPrimitive* p, unsigned int dim, float pos, RTCBounds* left, RTCBounds* right,
                     void* user) {
  const TriangleRows& t = static_cast<const Context*>(user)->verts[p->primID];
  RTCBounds* out[2] = {left, right};
#if defined(__SSE2__)
  // RTCBuildPrimitive and RTCBounds hold a box as two four-float rows: loaded and stored as they
  // are (the rows' fourth floats, ids and padding, are not computed on and are written as 0).
  const __m128 v[3] = {_mm_load_ps(t.v[0]), _mm_load_ps(t.v[1]), _mm_load_ps(t.v[2])};
  const float vd[3] = {t.v[0][dim], t.v[1][dim], t.v[2][dim]};
  __m128 lo[2], hi[2];
  detail::split_triangle_sse(v, vd, _mm_loadu_ps(&p->lower_x), _mm_loadu_ps(&p->upper_x), int(dim), pos, lo, hi);
  for (int s = 0; s < 2; ++s) _mm_storeu_ps(&out[s]->lower_x, lo[s]), _mm_storeu_ps(&out[s]->upper_x, hi[s]);
#else
  const Vec3 v[3] = {Vec3(t.v[0][0], t.v[0][1], t.v[0][2]), Vec3(t.v[1][0], t.v[1][1], t.v[1][2]),
                     Vec3(t.v[2][0], t.v[2][1], t.v[2][2])};
  const Bounds box{Vec3(p->lower_x, p->lower_y, p->lower_z), Vec3(p->upper_x, p->upper_y, p->upper_z)};
  Bounds side[2];
  split_triangle_bounds(v, box, int(dim), pos, side[0], side[1]);
  for (int s = 0; s < 2; ++s) {
    out[s]->lower_x = side[s].lo.x, out[s]->lower_y = side[s].lo.y, out[s]->lower_z = side[s].lo.z;
    out[s]->upper_x = side[s].hi.x, out[s]->upper_y = side[s].hi.y, out[s]->upper_z = side[s].hi.z;
    out[s]->align0 = out[s]->align1 = 0;
  }
#endif
}

// Depth-first flattening: parents before children.
BvhRef flatten(const BuildNode* n, Bvh& out) {
  if (n->leaf) {
    auto* l = static_cast<const BuildLeaf*>(n);
    BvhRef r{uint32_t(out.prim_indices.size()), l->count};
    out.prim_indices.insert(out.prim_indices.end(), l->ids, l->ids + l->count);
    return r;
  }
  auto* in = static_cast<const BuildInner*>(n);
  uint32_t index = uint32_t(out.nodes.size());
  out.nodes.emplace_back();
  for (unsigned c = 0; c < in->n; ++c) {
    BvhRef r = flatten(in->child[c], out);
    out.nodes[index].set(int(c), in->box[c], r);
  }
  return {index, 0};
}

// Embree's input references (the first prims.size() entries of `array`) and, with spatial splits,
// the context's packed triangles, on every thread (the vertex loads miss).
void fill_references(const Mesh& mesh, const std::vector<BuildPrim>& prims, bool split, RTCBuildPrimitive* array,
                     Context& ctx) {
  const size_t n = prims.size();
  if (split) {  // left uninitialised: every entry is written below
    ctx.tri.reset(new uint32_t[n]);
    ctx.verts.reset(new TriangleRows[n]);
  }
  parallel_for(n, size_t(1) << 16, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      RTCBuildPrimitive& r = array[i];
      r.lower_x = prims[i].box.lo.x, r.lower_y = prims[i].box.lo.y, r.lower_z = prims[i].box.lo.z;
      r.upper_x = prims[i].box.hi.x, r.upper_y = prims[i].box.hi.y, r.upper_z = prims[i].box.hi.z;
      r.geomID = 0;
      r.primID = split ? uint32_t(i) : prims[i].tri;
      if (!split) continue;
      ctx.tri[i] = prims[i].tri;
      for (int k = 0; k < 3; ++k) {
        const Vec3 x = mesh.vertex(prims[i].tri, k);
        float* row = ctx.verts[i].v[k];
        row[0] = x.x, row[1] = x.y, row[2] = x.z, row[3] = 0.0f;
      }
    }
  });
}

}  // namespace

BvhQuality parse_bvh_quality(const std::string& s) {
  if (s == "high") return BvhQuality::kHigh;
  if (s == "medium") return BvhQuality::kMedium;
  throw InvalidArgument("unknown BVH quality '" + s + "' (expected high or medium)");
}

const char* to_string(BvhQuality q) { return q == BvhQuality::kHigh ? "high" : "medium"; }

std::string embree_version() {
  return std::to_string(RTC_VERSION_MAJOR) + "." + std::to_string(RTC_VERSION_MINOR) + "." +
         std::to_string(RTC_VERSION_PATCH);
}

Bvh build_bvh_embree(const Mesh& mesh, const std::vector<BuildPrim>& prims, const BvhBuildOptions& o,
                     BvhBuildStats* stats) {
  if (prims.empty()) throw InvalidArgument("build_bvh_embree: no primitives");
  if (o.max_leaf < 1 || o.max_leaf > RTC_BUILD_MAX_PRIMITIVES_PER_LEAF)
    throw InvalidArgument("build_bvh_embree: max_leaf must be 1-" + std::to_string(RTC_BUILD_MAX_PRIMITIVES_PER_LEAF));
  if (!(o.split_capacity >= 0.0 && o.split_capacity <= kMaxSplitCapacity))
    throw InvalidArgument("build_bvh_embree: split_capacity must be in [0, " + std::to_string(int(kMaxSplitCapacity)) +
                          "]");
  Bvh out;
  for (const BuildPrim& p : prims) out.bounds.grow(p.box);

  const bool high = o.quality == BvhQuality::kHigh;
  // HIGH with room for split references takes Embree's spatial-split builder (0: none, binned SAH).
  const size_t n = prims.size();
  const size_t capacity = high && o.split_capacity > 0.0 ? n + size_t(double(n) * o.split_capacity) + 1 : n;
  const bool split = capacity > n;
  std::unique_ptr<RTCBuildPrimitive[]> array(new RTCBuildPrimitive[capacity]);  // Embree writes past n
  Context ctx;
  fill_references(mesh, prims, split, array.get(), ctx);

  RTCBVH bvh = rtcNewBVH(embree_device());
  embree_check("rtcNewBVH");
  RTCBuildArguments args = rtcDefaultBuildArguments();
  args.buildQuality = high ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM;
  args.maxBranchingFactor = BvhNode::kWidth;
  args.maxLeafSize = o.max_leaf;
  args.sahBlockSize = o.sah_block;
  args.traversalCost = o.cost_traversal;
  args.intersectionCost = o.cost_intersect;
  args.bvh = bvh;
  args.primitives = array.get();
  args.primitiveCount = n;
  args.primitiveArrayCapacity = capacity;
  args.createNode = create_node;
  args.setNodeChildren = set_children;
  args.setNodeBounds = set_bounds;
  args.createLeaf = create_leaf;
  args.splitPrimitive = split ? split_primitive : nullptr;
  args.userPtr = &ctx;
  auto* root = static_cast<BuildNode*>(rtcBuildBVH(&args));
  try {
    embree_check("rtcBuildBVH");
    NKD_CHECK(root != nullptr) << "rtcBuildBVH returned no root";
    out.root = flatten(root, out);
  } catch (...) {
    rtcReleaseBVH(bvh);
    throw;
  }
  rtcReleaseBVH(bvh);
  if (!out.root.is_leaf()) {
    // Tight root box: the union of the root's children (split references may be tighter).
    Bounds b;
    for (int c = 0; c < BvhNode::kWidth; ++c)
      if (!out.nodes[0].empty(c)) b.grow(out.nodes[0].box(c));
    out.bounds = b;
  }
  if (stats) {
    stats->input_refs = prims.size();
    stats->leaf_refs = out.prim_indices.size();
  }
  return out;
}

Bvh build_bvh_embree(const Mesh& mesh, const BvhBuildOptions& o, BvhBuildStats* stats) {
  std::vector<BuildPrim> prims(mesh.triangle_count());
  for (size_t i = 0; i < prims.size(); ++i) prims[i] = {mesh.triangle_bounds(i), uint32_t(i)};
  return build_bvh_embree(mesh, prims, o, stats);
}

}  // namespace nkd
