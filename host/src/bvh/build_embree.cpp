// SPDX-License-Identifier: MIT
#include "nkd/bvh/build_embree.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <new>

#include "embree_device.h"
#include "nkd/core/error.h"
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

struct Context {
  const Mesh* mesh;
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

void* create_leaf(RTCThreadLocalAllocator alloc, const RTCBuildPrimitive* prims, size_t count, void*) {
  void* mem = rtcThreadLocalAlloc(alloc, sizeof(BuildLeaf) + sizeof(uint32_t) * count, 16);
  auto* l = new (mem) BuildLeaf();
  l->leaf = true;
  // Fragments of one triangle split into the same leaf are one reference.
  uint32_t* ids = l->ids;
  for (size_t i = 0; i < count; ++i) ids[i] = prims[i].primID;
  std::sort(ids, ids + count);
  l->count = uint32_t(std::unique(ids, ids + count) - ids);
  return l;
}

// Spatial split of a reference at a plane (clip.h: the way Embree splits its own triangles).
void split_primitive(const RTCBuildPrimitive* p, unsigned int dim, float pos, RTCBounds* left, RTCBounds* right,
                     void* user) {
  const Mesh& mesh = *static_cast<Context*>(user)->mesh;
  const UVec3 t = mesh.triangles[p->primID];
  const Vec3 v[3] = {mesh.positions[t[0]], mesh.positions[t[1]], mesh.positions[t[2]]};
  const Bounds box{Vec3(p->lower_x, p->lower_y, p->lower_z), Vec3(p->upper_x, p->upper_y, p->upper_z)};
  Bounds side[2];
  split_triangle_bounds(v, box, int(dim), pos, side[0], side[1]);
  RTCBounds* out[2] = {left, right};
  for (int s = 0; s < 2; ++s) {
    out[s]->lower_x = side[s].lo.x, out[s]->lower_y = side[s].lo.y, out[s]->lower_z = side[s].lo.z;
    out[s]->upper_x = side[s].hi.x, out[s]->upper_y = side[s].hi.y, out[s]->upper_z = side[s].hi.z;
    out[s]->align0 = out[s]->align1 = 0;
  }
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
  Bvh out;
  for (const BuildPrim& p : prims) out.bounds.grow(p.box);

  const bool high = o.quality == BvhQuality::kHigh;
  size_t capacity = high ? prims.size() + size_t(double(prims.size()) * o.split_capacity) + 1 : prims.size();
  std::vector<RTCBuildPrimitive> array(capacity);
  for (size_t i = 0; i < prims.size(); ++i) {
    RTCBuildPrimitive& r = array[i];
    r.lower_x = prims[i].box.lo.x, r.lower_y = prims[i].box.lo.y, r.lower_z = prims[i].box.lo.z;
    r.upper_x = prims[i].box.hi.x, r.upper_y = prims[i].box.hi.y, r.upper_z = prims[i].box.hi.z;
    r.geomID = 0;
    r.primID = prims[i].tri;
  }

  RTCBVH bvh = rtcNewBVH(embree_device());
  embree_check("rtcNewBVH");
  Context ctx{&mesh};
  RTCBuildArguments args = rtcDefaultBuildArguments();
  args.buildQuality = high ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM;
  args.maxBranchingFactor = BvhNode::kWidth;
  args.maxLeafSize = o.max_leaf;
  args.sahBlockSize = o.sah_block;
  args.traversalCost = o.cost_traversal;
  args.intersectionCost = o.cost_intersect;
  args.bvh = bvh;
  args.primitives = array.data();
  args.primitiveCount = prims.size();
  args.primitiveArrayCapacity = capacity;
  args.createNode = create_node;
  args.setNodeChildren = set_children;
  args.setNodeBounds = set_bounds;
  args.createLeaf = create_leaf;
  args.splitPrimitive = high ? split_primitive : nullptr;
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
