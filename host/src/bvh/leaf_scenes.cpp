// SPDX-License-Identifier: MIT
#include "nkd/bvh/leaf_scenes.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <limits>

#include "embree_device.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/kdtree/populate.h"

namespace nkd {
namespace {

struct Scene {
  RTCScene scene = nullptr;
  std::vector<uint32_t> ids;  // Embree's primID -> the mesh's triangle
};

}  // namespace

struct LeafScenes::Impl {
  std::vector<float> vertices;  // the mesh's, padded for Embree's 16-byte loads; shared by all
  std::vector<Scene> scenes;    // the non-empty cells, in the top's leaf order
  RTCScene root = nullptr;      // one instance per cell scene; instance k is scenes[k]
  ~Impl() {
    if (root) rtcReleaseScene(root);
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

  // The scene of instances (identity transforms: Embree's hits in an instance are those of its
  // scene to the bit), at the cells' quality.
  void build_root(RTCBuildQuality q) {
    RTCDevice device = embree_device();
    root = rtcNewScene(device);
    rtcSetSceneBuildQuality(root, q);
    const float identity[12] = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
    for (size_t k = 0; k < scenes.size(); ++k) {
      RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_INSTANCE);
      rtcSetGeometryInstancedScene(g, scenes[k].scene);
      rtcSetGeometryTransform(g, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, identity);
      rtcCommitGeometry(g);
      rtcAttachGeometryByID(root, g, unsigned(k));
      rtcReleaseGeometry(g);
    }
    rtcCommitScene(root);
  }
};

// Each triangle goes to the cell of its centroid, found by populate_points over the centroids
// (the same descent, a point on a plane going right), so every cell lists its triangles ascending
// and each triangle is in exactly one scene.
LeafScenes::LeafScenes(const KdTree& top, const Mesh& mesh, BvhQuality quality, LeafScenesReport* report)
    : impl_(new Impl) {
  if (mesh.triangle_count() == 0) throw InvalidArgument("LeafScenes: the mesh has no triangles");
  embree_device();  // start-up outside the timed build
  LeafScenesReport rep;
  rep.triangles = mesh.triangle_count();
  Impl& m = *impl_;
  Timer t;
  const size_t nt = mesh.triangle_count();
  std::vector<Vec3> centroids(nt);
  parallel_for(nt, 1 << 14, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      // The vertices a few triangles ahead: their loads are most of the time otherwise.
      if (i + 8 < e)
        for (int k = 0; k < 3; ++k) __builtin_prefetch(&mesh.positions[mesh.triangles[i + 8][k]]);
      centroids[i] = (mesh.vertex(i, 0) + mesh.vertex(i, 1) + mesh.vertex(i, 2)) * (1.0f / 3.0f);
    }
  });
  const KdTree pop = populate_points(top, centroids);
  for (const KdNode& n : pop.nodes) {
    if (!n.is_leaf()) continue;
    if (n.count() == 0) {
      ++rep.empty_leaves;
      continue;
    }
    m.scenes.emplace_back();
    m.scenes.back().ids.assign(pop.prim_indices.begin() + n.first(), pop.prim_indices.begin() + n.first() + n.count());
    rep.references += n.count();
  }
  rep.top_leaves = pop.leaf_count();
  m.vertices.resize(3 * mesh.positions.size() + 1);
  parallel_for(mesh.positions.size(), 1 << 16, [&](size_t b, size_t e) {
    std::copy(&mesh.positions[b].x, &mesh.positions[b].x + 3 * (e - b), m.vertices.begin() + 3 * b);
  });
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
  m.build_root(q);
  embree_check("rtcCommitScene (leaf scenes)");
  rep.ms_leaves = t.ms();
  if (report) *report = rep;
}

LeafScenes::~LeafScenes() = default;

Hit LeafScenes::intersect(const Ray& ray) const {
  const Impl& m = *impl_;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh = embree_ray(ray, ray.tnear, ray.tfar);
  rtcIntersect1(m.root, &ctx, &rh);
  Hit h;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return h;
  h.t = rh.ray.tfar;
  h.tri = m.scenes[rh.hit.instID[0]].ids[rh.hit.primID];
  h.u = rh.hit.u, h.v = rh.hit.v;
  return h;
}

bool LeafScenes::occluded(const Ray& ray) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay r = embree_ray(ray, ray.tnear, ray.tfar).ray;
  rtcOccluded1(impl_->root, &ctx, &r);
  return r.tfar == -std::numeric_limits<float>::infinity();
}

}  // namespace nkd
