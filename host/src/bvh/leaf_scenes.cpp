// SPDX-License-Identifier: MIT
#include "nkd/bvh/leaf_scenes.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "embree_device.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/kdtree/populate.h"

namespace nkd {
namespace {

// A node of the top: its box (the cell, cut to the bounds of the triangles that reach it) and
// either two children or a scene.
struct TopNode {
  Bounds box;
  uint32_t child[2] = {0, 0};
  int scene = -1;  // leaf: index into scenes, -1 for an empty cell; inner: -2
};

struct Scene {
  RTCScene scene = nullptr;
  std::vector<uint32_t> ids;  // Embree's primID -> the mesh's triangle
};

constexpr float kGamma3 = (3.0f * 0x1.0p-24f) / (1.0f - 3.0f * 0x1.0p-24f);
constexpr float kStretchSlack = 0x1.0p-10f;  // see LeafScenes::intersect
constexpr int kMaxTopDepth = 60;             // the walks' stacks hold depth + 1 entries

// Where the ray is inside `b` within [t0, t1] (false if nowhere). Conservative as the tracer's:
// the exit distance is widened, so rounding never loses a cell the ray touches.
bool slab(const Bounds& b, const Vec3& org, const Vec3& inv, float& t0, float& t1) {
  constexpr float kExitScale = 1.0f + 2.0f * kGamma3;  // traverse.cpp's
  if (b.is_empty()) return false;
  for (int a = 0; a < 3; ++a) {
    float n = (b.lo[a] - org[a]) * inv[a], f = (b.hi[a] - org[a]) * inv[a];
    if (n > f) std::swap(n, f);
    t0 = std::max(t0, n);
    t1 = std::min(t1, f * kExitScale);
  }
  return t0 <= t1;
}

}  // namespace

struct LeafScenes::Impl {
  std::vector<float> vertices;  // the mesh's, padded for Embree's 16-byte loads; shared by all
  std::vector<TopNode> nodes;   // pre-order, root 0
  std::vector<Scene> scenes;
  ~Impl() {
    for (Scene& s : scenes)
      if (s.scene) rtcReleaseScene(s.scene);
  }

  void build_scene(const Mesh& mesh, Scene& s, RTCBuildQuality q) {
    RTCDevice device = embree_device();
    s.scene = rtcNewScene(device);
    rtcSetSceneBuildQuality(s.scene, q);
    RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetGeometryBuildQuality(geom, q);
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices.data(), 0,
                               3 * sizeof(float), mesh.positions.size());
    auto* ix = static_cast<uint32_t*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), s.ids.size()));
    for (size_t i = 0; i < s.ids.size(); ++i)
      for (int a = 0; a < 3; ++a) ix[3 * i + a] = mesh.triangles[s.ids[i]][a];
    rtcCommitGeometry(geom);
    rtcAttachGeometry(s.scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(s.scene);
  }
};

LeafScenes::LeafScenes(const KdTree& top, const Mesh& mesh, BvhQuality quality, LeafScenesReport* report)
    : impl_(new Impl) {
  if (mesh.triangle_count() == 0) throw InvalidArgument("LeafScenes: the mesh has no triangles");
  if (top.depth() > kMaxTopDepth)
    throw InvalidArgument("LeafScenes: a top of depth " + std::to_string(top.depth()) + " (at most " +
                          std::to_string(kMaxTopDepth) + ")");
  embree_device();  // start-up outside the timed build
  LeafScenesReport rep;
  rep.triangles = mesh.triangle_count();
  Impl& m = *impl_;
  Timer t;
  std::vector<Bounds> reach;  // each cell cut to its triangles' bounds: where they can be hit in it
  KdTree pop = populate_triangles(top, mesh, &reach);
  m.nodes.resize(pop.nodes.size());
  std::vector<uint32_t> leaves;
  for (uint32_t i = 0; i < pop.nodes.size(); ++i) {
    const KdNode& n = pop.nodes[i];
    m.nodes[i].scene = -2;
    if (!n.is_leaf()) {
      m.nodes[i].child[0] = i + 1, m.nodes[i].child[1] = n.right();
      continue;
    }
    m.nodes[i].scene = -1;
    if (n.count() == 0) {
      ++rep.empty_leaves;
      continue;
    }
    m.nodes[i].scene = int(m.scenes.size());
    m.scenes.emplace_back();
    m.scenes.back().ids.assign(pop.prim_indices.begin() + n.first(), pop.prim_indices.begin() + n.first() + n.count());
    leaves.push_back(i);
    rep.references += n.count();
  }
  rep.top_leaves = pop.leaf_count();
  m.vertices.resize(3 * mesh.positions.size() + 1);
  parallel_for(mesh.positions.size(), 1 << 16, [&](size_t b, size_t e) {
    std::copy(&mesh.positions[b].x, &mesh.positions[b].x + 3 * (e - b), m.vertices.begin() + 3 * b);
  });
  for (uint32_t i : leaves) m.nodes[i].box = reach[i];  // inner boxes: their children's union
  for (size_t i = m.nodes.size(); i-- > 0;)
    if (m.nodes[i].scene == -2)
      for (uint32_t c : m.nodes[i].child) m.nodes[i].box.grow(m.nodes[c].box);
  rep.ms_distribute = t.ms();

  // The scenes, largest first, on every thread; each commit also uses Embree's own threads.
  t.reset();
  std::vector<size_t> order(m.scenes.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return m.scenes[a].ids.size() > m.scenes[b].ids.size(); });
  const RTCBuildQuality q = quality == BvhQuality::kHigh ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM;
  // (One commit at a time, each on Embree's threads, measured the same.)
  parallel_for_dynamic(order.size(), 1, [&](size_t b, size_t e) {
    for (size_t k = b; k < e; ++k) m.build_scene(mesh, m.scenes[order[k]], q);
  });
  embree_check("rtcCommitScene (leaf scenes)");
  rep.ms_leaves = t.ms();
  if (report) *report = rep;
}

LeafScenes::~LeafScenes() = default;

namespace {

struct Walk {
  Vec3 inv;
  explicit Walk(const Ray& r) {
    for (int a = 0; a < 3; ++a) {
      float d = r.dir[a];
      if (std::fabs(d) < 1e-30f) d = std::copysign(1e-30f, d);  // as the tracer: a far slab, no NaN
      inv[a] = 1.0f / d;
    }
  }
};

}  // namespace

// Each scene is asked only for the ray's stretch inside its cell's box, widened by 2^-10 of the
// distances either way: Embree's hit distance on a triangle in a cell's face (walls on split
// planes in game levels) can round outside the box's slab distances by more than their own
// rounding. The walk then goes on to the cells that start before the best hit so far, so the
// widening only costs work, never a hit.
Hit LeafScenes::intersect(const Ray& ray) const {
  const Impl& m = *impl_;
  const Walk w(ray);
  Hit best;
  struct Item {
    uint32_t node;
    float t0, t1;
  } stack[kMaxTopDepth + 4];
  int top = 0;
  float t0 = ray.tnear, t1 = ray.tfar;
  if (!slab(m.nodes[0].box, ray.org, w.inv, t0, t1)) return best;
  stack[top++] = {0, t0, t1};
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  while (top > 0) {
    const Item it = stack[--top];
    const float lo = std::max(ray.tnear, it.t0 - std::fabs(it.t0) * kStretchSlack);
    if (lo > best.t) continue;
    const TopNode& n = m.nodes[it.node];
    if (n.scene >= 0) {
      const Scene& s = m.scenes[size_t(n.scene)];
      RTCRayHit rh =
          embree_ray(ray, lo, std::min(best.t, std::min(ray.tfar, it.t1 + std::fabs(it.t1) * kStretchSlack)));
      rtcIntersect1(s.scene, &ctx, &rh);
      if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
      const uint32_t tri = s.ids[rh.hit.primID];
      if (rh.ray.tfar < best.t || tri < best.tri) {  // Embree's hit is at or before the best
        best.t = rh.ray.tfar;
        best.tri = tri, best.u = rh.hit.u, best.v = rh.hit.v;
      }
      continue;
    }
    if (n.scene == -1) continue;
    Item child[2];
    bool in[2];
    for (int c = 0; c < 2; ++c) {
      child[c] = {n.child[c], ray.tnear, ray.tfar};
      in[c] = slab(m.nodes[n.child[c]].box, ray.org, w.inv, child[c].t0, child[c].t1);
    }
    const int near = child[1].t0 < child[0].t0 ? 1 : 0;  // the far child below the near one on the stack
    for (int c : {1 - near, near})
      if (in[c]) stack[top++] = child[c];
  }
  return best;
}

bool LeafScenes::occluded(const Ray& ray) const {
  const Impl& m = *impl_;
  const Walk w(ray);
  uint32_t stack[kMaxTopDepth + 4];
  int top = 0;
  stack[top++] = 0;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  while (top > 0) {
    const TopNode& n = m.nodes[stack[--top]];
    float t0 = ray.tnear, t1 = ray.tfar;
    if (n.scene == -1 || !slab(n.box, ray.org, w.inv, t0, t1)) continue;
    if (n.scene >= 0) {
      RTCRay r = embree_ray(ray, std::max(ray.tnear, t0 - std::fabs(t0) * kStretchSlack),
                            std::min(ray.tfar, t1 + std::fabs(t1) * kStretchSlack))
                     .ray;
      rtcOccluded1(m.scenes[size_t(n.scene)].scene, &ctx, &r);
      if (r.tfar == -std::numeric_limits<float>::infinity()) return true;
      continue;
    }
    stack[top++] = n.child[1];
    stack[top++] = n.child[0];
  }
  return false;
}

}  // namespace nkd
