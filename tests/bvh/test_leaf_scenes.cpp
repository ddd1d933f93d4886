// SPDX-License-Identifier: MIT
// The hybrid with Embree scenes below its top (leaf_scenes.h): closest and any hits equal those of
// Embree's own scene over the whole mesh, on the default scene and the shared ones, for tops with
// empty cells, a triangle across many cells, axis-parallel rays and rays that start inside cells;
// each triangle in one cell; and the facade's option.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "nkd/bvh/embree_scene.h"
#include "nkd/bvh/leaf_scenes.h"
#include "nkd/bvh/pipeline.h"
#include "nkd/core/rng.h"
#include "nkd/io/gltf.h"
#include "nkd/io/scenes.h"
#include "nkd/nkd_rt.h"
#include "nkd/render/path_tracer.h"
#include "test_support.h"

using namespace nkd;

namespace {

KdTree greedy_top(const Mesh& mesh, int depth) {
  RtBuildRequest req;
  req.builder = Builder::kGreedy;
  req.depth = depth;
  RtBuildReport rep;
  return build_rt_top(mesh, req, {}, rep);
}

// Rays from around and inside the box towards random points in it; every 5th along an axis
// (zero components), every 7th starting at a random point inside, some with tnear > 0.
std::vector<Ray> rays_for(const Mesh& mesh, size_t n, uint64_t seed) {
  const Bounds b = mesh.bounds();
  const Vec3 c = 0.5f * (b.lo + b.hi), e = b.extent();
  Rng rng(seed);
  std::vector<Ray> rays(n);
  for (size_t i = 0; i < n; ++i) {
    Ray& r = rays[i];
    Vec3 o, target;
    const float spread = i % 7 == 0 ? 1.0f : 3.0f;
    for (int a = 0; a < 3; ++a) {
      o[a] = c[a] + float(rng.uniform() - 0.5) * spread * e[a];
      target[a] = c[a] + float(rng.uniform() - 0.5) * e[a];
    }
    r.org = o;
    r.dir = glm::normalize(target - o);
    if (i % 5 == 0) r.dir = Vec3(0.0f), r.dir[int(i / 5 % 3)] = i % 2 ? 1.0f : -1.0f;
    if (i % 11 == 0) r.tnear = 0.1f * glm::length(e);
  }
  return rays;
}

// Hits of the leaf scenes against Embree's own scene: the same triangle at the same distance,
// ties (a ray through a shared edge) apart.
void expect_embree_hits(const Mesh& mesh, const LeafScenes& ls, const std::vector<Ray>& rays, const char* what) {
  EmbreeScene es(mesh, BvhQuality::kHigh);
  std::vector<Hit> ours(rays.size());
  size_t hits = 0, occ_diff = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    ours[i] = ls.intersect(rays[i]);
    hits += ours[i].hit();
    occ_diff += ls.occluded(rays[i]) != es.occluded(rays[i]);
  }
  EmbreeAgreement a = compare_with_embree(mesh, es, rays, ours);
  EXPECT_GT(hits, rays.size() / 10) << what;
  EXPECT_EQ(a.hit_miss, 0u) << what;
  EXPECT_EQ(a.far, 0u) << what;
  EXPECT_EQ(a.other_triangle, 0u) << what;
  EXPECT_EQ(occ_diff, 0u) << what;
}

}  // namespace

TEST(LeafScenes, HitsEqualEmbreesOwnSceneOnTheDefaultScene) {
  const Scene scene = load_gltf("data/koala_scan.glb");
  for (BvhQuality q : {BvhQuality::kMedium, BvhQuality::kHigh})
    for (int depth : {0, 3, 5}) {
      LeafScenesReport rep;
      LeafScenes ls(greedy_top(scene.mesh, depth), scene.mesh, q, &rep);
      EXPECT_EQ(rep.top_leaves, size_t(1) << depth);
      EXPECT_EQ(rep.references, scene.mesh.triangle_count());  // each triangle in one cell
      EXPECT_EQ(rep.duplication(), 0.0);
      std::vector<Ray> rays = rays_for(scene.mesh, 6000, 3 + depth);
      for (const Camera& c : scene_views(scene)) {
        auto p = primary_rays(c, 48, 32, 1, 2);
        rays.insert(rays.end(), p.begin(), p.end());
      }
      expect_embree_hits(scene.mesh, ls, rays, depth == 0 ? "depth 0" : depth == 3 ? "depth 3" : "depth 5");
    }
}

TEST(LeafScenes, CellsWithoutTrianglesAndTrianglesInManyCells) {
  // Two far-apart clusters of small triangles and one big triangle across the gap: a top built on
  // the clusters' samples has cells with nothing in them, and the big triangle crosses most cells
  // (its cell's scene then overlaps the others).
  Mesh m;
  Rng rng(5);
  for (int cluster = 0; cluster < 2; ++cluster)
    for (int t = 0; t < 400; ++t) {
      const Vec3 base(float(cluster) * 10.0f + float(rng.uniform()), float(rng.uniform()), float(rng.uniform()));
      const uint32_t v = uint32_t(m.positions.size());
      m.positions.insert(m.positions.end(), {base, base + Vec3(0.05f, 0, 0), base + Vec3(0, 0.05f, 0.02f)});
      m.triangles.push_back(UVec3(v, v + 1, v + 2));
    }
  const uint32_t v = uint32_t(m.positions.size());
  m.positions.insert(m.positions.end(), {Vec3(-1, 0.5f, -1), Vec3(12, 0.5f, -1), Vec3(5, 0.5f, 3)});
  m.triangles.push_back(UVec3(v, v + 1, v + 2));
  KdTree top = greedy_top(m, 4);
  LeafScenesReport rep;
  LeafScenes ls(top, m, BvhQuality::kHigh, &rep);
  EXPECT_EQ(rep.references, m.triangle_count());
  EXPECT_GT(rep.empty_leaves, 0u);
  expect_embree_hits(m, ls, rays_for(m, 8000, 9), "clusters");
}

TEST(LeafScenes, HitsEqualEmbreesOwnSceneOnSharedScenes) {
  const std::string dir = test::scenes_dir();
  if (dir.empty()) GTEST_SKIP() << "../shared/scenes not present";
  size_t tested = 0;
  for (const auto& entry : read_scene_manifest(dir)) {
    if (entry.triangles > 400000) continue;
    const Scene scene = load_gltf(entry.path);
    LeafScenes ls(greedy_top(scene.mesh, 4), scene.mesh, BvhQuality::kHigh);
    std::vector<Ray> rays = rays_for(scene.mesh, 3000, 17);
    for (const Camera& c : scene_views(scene)) {
      auto p = primary_rays(c, 48, 32, 1, 2);
      rays.insert(rays.end(), p.begin(), p.end());
    }
    expect_embree_hits(scene.mesh, ls, rays, entry.file.c_str());
    ++tested;
  }
  EXPECT_GE(tested, 5u);
}

TEST(LeafScenes, TheFacadeBuildsThemOnRequest) {
  const Scene scene = load_gltf("data/koala_scan.glb");
  RayOptions o;
  o.builder = Builder::kGreedy;
  o.leaves = RayLeaves::kScene;
  RayScene rs(scene.mesh, o);
  EXPECT_EQ(rs.bvh(), nullptr);
  const auto info = nlohmann::json::parse(rs.report_json());
  EXPECT_EQ(info["expansion"], "scene");
  EXPECT_FALSE(info.contains("sah_cost"));
  EXPECT_GT(info["ms_build"].get<double>(), 0.0);
  std::vector<Ray> rays = rays_for(scene.mesh, 2000, 4);
  std::vector<Hit> hits;
  rs.intersect(rays, hits);
  EmbreeScene es(scene.mesh);
  EmbreeAgreement a = compare_with_embree(scene.mesh, es, rays, hits);
  EXPECT_EQ(a.hit_miss + a.far + a.other_triangle, 0u);
  EXPECT_THROW(parse_ray_leaves("bvhs"), InvalidArgument);
  EXPECT_EQ(parse_ray_leaves(to_string(RayLeaves::kScene)), RayLeaves::kScene);
}
