// SPDX-License-Identifier: MIT
#include "nkd/bvh/leaf_scenes.h"

#include <embree3/rtcore.h>

#include <algorithm>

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

  // The scene of instances (identity transforms: Embree's hits in an instance are those of its
  // scene to the bit), at the cells' quality.
  void build_root(BvhQuality quality) {
    RTCDevice device = embree_device();
    root = rtcNewScene(device);
    rtcSetSceneBuildQuality(root, embree_quality(quality));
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
  // (One commit at a time, each on Embree's threads, measured the same.)
  parallel_for_dynamic(order.size(), 1, [&](size_t b, size_t e) {
    for (size_t k = b; k < e; ++k) {
      Scene& s = m.scenes[order[k]];
      s.scene = embree_triangle_scene(mesh, s.ids.data(), s.ids.size(), m.vertices.data(), quality);
    }
  });
  m.build_root(quality);
  embree_check("rtcCommitScene (leaf scenes)");
  rep.ms_leaves = t.ms();
  if (report) *report = rep;
}

LeafScenes::~LeafScenes() = default;

Hit LeafScenes::intersect(const Ray& ray) const {
  uint32_t inst = 0;
  Hit h = embree_intersect(impl_->root, ray, &inst);
  if (h.hit()) h.tri = impl_->scenes[inst].ids[h.tri];  // the instance is the cell's scene
  return h;
}

bool LeafScenes::occluded(const Ray& ray) const { return embree_occluded(impl_->root, ray); }

}  // namespace nkd
