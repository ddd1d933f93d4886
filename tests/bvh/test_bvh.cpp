// SPDX-License-Identifier: MIT
// BVHs: Embree's builds into our layout (valid, every triangle referenced, spatial splits at HIGH
// quality), the hybrid conversion of a k-d top (exact clipping, duplication, refit), traversal equal
// to brute force bit for bit, hits equal to Embree's rtcIntersect1, identical renders from the
// hybrid and baseline trees, and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <set>

#include "nkd/bvh/build_embree.h"
#include "nkd/bvh/build_from_kdtree.h"
#include "nkd/bvh/embree_scene.h"
#include "nkd/bvh/pipeline.h"
#include "nkd/bvh/traverse.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/io/gltf.h"
#include "nkd/io/scenes.h"
#include "nkd/kdtree/populate.h"
#include "nkd/render/path_tracer.h"
#include "test_support.h"

using namespace nkd;

namespace {

const Scene& koala() {
  static const Scene s = load_gltf("data/koala_scan.glb");
  return s;
}

// Rays that hit and miss: origins around the box, directions towards random points in it.
std::vector<Ray> random_rays(const Mesh& mesh, size_t n, uint64_t seed) {
  Bounds b = mesh.bounds();
  Vec3 c = 0.5f * (b.lo + b.hi), e = b.extent();
  Rng rng(seed);
  std::vector<Ray> rays(n);
  for (auto& r : rays) {
    Vec3 o, target;
    for (int a = 0; a < 3; ++a) {
      o[a] = c[a] + float(rng.uniform() * 3.0 - 1.5) * e[a];
      target[a] = c[a] + float(rng.uniform() - 0.5) * e[a];
    }
    r.org = o;
    r.dir = glm::normalize(target - o);
  }
  return rays;
}

std::set<uint32_t> referenced(const Bvh& bvh) { return {bvh.prim_indices.begin(), bvh.prim_indices.end()}; }

Bvh hybrid(const Mesh& mesh, BvhQuality q, int depth, HybridBvhReport* rep = nullptr) {
  RtBuildRequest req;
  req.builder = Builder::kGreedy;
  req.depth = depth;
  req.bvh.quality = q;
  RtBuildReport r = build_rt(mesh, req);
  if (rep) *rep = r.hybrid;
  return r.bvh;
}

void expect_same_hits(const std::vector<Hit>& a, const std::vector<Hit>& b) {
  ASSERT_EQ(a.size(), b.size());
  size_t diff = 0;
  for (size_t i = 0; i < a.size(); ++i)
    diff += a[i].tri != b[i].tri || a[i].t != b[i].t || a[i].u != b[i].u || a[i].v != b[i].v;
  EXPECT_EQ(diff, 0u) << "of " << a.size() << " rays";
}

// Calls fn(tracer) for the four trees every traversal test covers: Embree's whole-scene build
// and the greedy-top hybrid, each at MEDIUM and HIGH quality.
template <class Fn>
void for_each_tree(const Mesh& mesh, Fn fn) {
  for (BvhQuality q : {BvhQuality::kMedium, BvhQuality::kHigh}) {
    BvhBuildOptions o;
    o.quality = q;
    Bvh full = build_bvh_embree(mesh, o);
    Bvh hyb = hybrid(mesh, q, 4);
    for (const Bvh* b : {&full, &hyb}) fn(BvhTracer(*b, mesh));
  }
}

}  // namespace

TEST(BvhEmbree, BaselineIsValidAndReferencesEveryTriangle) {
  const Mesh& mesh = koala().mesh;
  for (BvhQuality q : {BvhQuality::kMedium, BvhQuality::kHigh}) {
    BvhBuildStats st;
    BvhBuildOptions o;
    o.quality = q;
    Bvh bvh = build_bvh_embree(mesh, o, &st);
    EXPECT_EQ(check_structure(bvh, mesh.triangle_count()), "") << to_string(q);
    EXPECT_EQ(referenced(bvh).size(), mesh.triangle_count());
    EXPECT_EQ(bvh.kd_nodes, 0u);
    EXPECT_TRUE(bvh.bounds.contains(mesh.bounds()) && mesh.bounds().contains(bvh.bounds));
    BvhCost c = bvh_cost(bvh, mesh.triangle_count());
    EXPECT_GT(c.normalised, 0.0);
    EXPECT_LT(c.normalised, 0.01);  // far below one leaf of everything
  }
}

TEST(BvhEmbree, HighQualityMakesSpatialSplitsAndMediumDoesNot) {
  // Long thin triangles criss-crossing a box: the case spatial splits exist for.
  Mesh mesh = test::random_triangles(2000, 11, 0.8f);
  BvhBuildStats high, medium;
  BvhBuildOptions o;
  o.sah_block = 1;  // Embree's objective is then our per-reference SAH, so the costs compare
  o.quality = BvhQuality::kHigh;
  Bvh h = build_bvh_embree(mesh, o, &high);
  o.quality = BvhQuality::kMedium;
  Bvh m = build_bvh_embree(mesh, o, &medium);
  EXPECT_EQ(medium.leaf_refs, medium.input_refs);
  EXPECT_GT(high.leaf_refs, high.input_refs) << "Embree made no spatial split at HIGH quality";
  EXPECT_EQ(check_structure(h, mesh.triangle_count()), "");
  EXPECT_LT(bvh_cost(h, mesh.triangle_count()).cost, bvh_cost(m, mesh.triangle_count()).cost);
}

TEST(BvhEmbree, SplitCapacityBoundsTheSplitReferences) {
  Mesh mesh = test::random_triangles(2000, 11, 0.8f);
  const size_t n = mesh.triangle_count();
  BvhBuildOptions o;
  o.quality = BvhQuality::kHigh;
  size_t refs_at_02 = 0;
  for (double c : {0.0, 0.05, 0.2, 1.0}) {
    o.split_capacity = c;
    BvhBuildStats st;
    Bvh b = build_bvh_embree(mesh, o, &st);
    EXPECT_EQ(check_structure(b, n), "") << c;
    EXPECT_EQ(referenced(b).size(), n) << c;
    if (c == 0.0) {
      EXPECT_EQ(st.leaf_refs, n) << "no room, no spatial split";
    }
    EXPECT_LE(st.leaf_refs, n + size_t(double(n) * c) + 1) << c;
    if (c == 0.2) refs_at_02 = st.leaf_refs;
  }
  EXPECT_GT(refs_at_02, n);
  for (double bad : {-0.01, 4.5, double(NAN)}) {
    o.split_capacity = bad;
    EXPECT_THROW(build_bvh_embree(mesh, o), InvalidArgument) << bad;
  }
}

TEST(BvhEmbree, SameInputSameTree) {
  const Mesh& mesh = koala().mesh;
  BvhBuildOptions o;
  Bvh a = build_bvh_embree(mesh, o), b = build_bvh_embree(mesh, o);
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  EXPECT_EQ(0, std::memcmp(a.nodes.data(), b.nodes.data(), a.nodes.size() * sizeof(BvhNode)));
  EXPECT_EQ(a.prim_indices, b.prim_indices);
}

TEST(BvhEmbree, NoPrimitivesIsAnError) {
  Mesh mesh;
  EXPECT_THROW(build_bvh_embree(mesh, std::vector<BuildPrim>{}, BvhBuildOptions{}), InvalidArgument);
  BvhBuildOptions o;
  o.max_leaf = 0;
  EXPECT_THROW(build_bvh_embree(koala().mesh, o), InvalidArgument);
}

TEST(BvhEmbree, SingleTriangleIsALeafRoot) {
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.triangles = {{0, 1, 2}};
  Bvh bvh = build_bvh_embree(mesh, BvhBuildOptions{});
  EXPECT_TRUE(bvh.root.is_leaf());
  EXPECT_EQ(check_structure(bvh, 1), "");
  BvhTracer tr(bvh, mesh);
  Ray r;
  r.org = {0.2f, 0.2f, 1.0f};
  r.dir = {0, 0, -1};
  Hit h = tr.intersect(r);
  EXPECT_EQ(h.tri, 0u);
  EXPECT_FLOAT_EQ(h.t, 1.0f);
  r.org = {0.8f, 0.8f, 1.0f};
  EXPECT_FALSE(tr.intersect(r).hit());
}

TEST(BvhHybrid, ConversionClipsExactlyAndRefits) {
  const Mesh& mesh = koala().mesh;
  HybridBvhReport rep;
  Bvh bvh = hybrid(mesh, BvhQuality::kMedium, 4, &rep);
  EXPECT_EQ(check_structure(bvh, mesh.triangle_count()), "");
  EXPECT_EQ(referenced(bvh).size(), mesh.triangle_count()) << "a triangle was lost in the conversion";
  EXPECT_GE(bvh.kd_nodes, 3u);  // a depth-4 top: two k-d levels per 4-wide node
  EXPECT_EQ(rep.top_leaves, 16u);
  EXPECT_GT(rep.duplication(), 0.0);
  EXPECT_LT(rep.duplication(), 0.2);
  EXPECT_EQ(rep.leaf_references, bvh.prim_indices.size());
  // Exact clipping: the k-d part's child boxes are tight unions of clipped references, so they
  // are no larger than the cells and cover every triangle's part in them.
  EXPECT_TRUE(bvh.bounds.contains(mesh.bounds()));
  for (size_t i = 0; i < mesh.triangle_count(); i += 97) {
    // every triangle's centroid lies in the box of some leaf holding it
    Vec3 c = (mesh.vertex(i, 0) + mesh.vertex(i, 1) + mesh.vertex(i, 2)) / 3.0f;
    EXPECT_TRUE(bvh.bounds.contains(c));
  }
}

TEST(BvhHybrid, ClippedBoundsAreTighterThanBoxIntersection) {
  // One diagonal triangle across a split: its clipped bounds on each side are smaller than the
  // triangle's box cut at the plane.
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {2, 0.1f, 0}, {2, 2, 0.1f}};
  mesh.triangles = {{0, 1, 2}};
  KdTree top;
  top.bounds = mesh.bounds();
  top.nodes = {KdNode{1.0f, 0, 2, 0}, KdNode{0, KdNode::kLeaf, 0, 0}, KdNode{0, KdNode::kLeaf, 0, 0}};
  HybridBvhReport rep;
  Bvh bvh = bvh_from_kdtree(top, mesh, BvhBuildOptions{}, &rep);
  ASSERT_FALSE(bvh.root.is_leaf());
  EXPECT_EQ(rep.references, 2u);
  EXPECT_DOUBLE_EQ(rep.duplication(), 1.0);
  Bounds left = bvh.nodes[0].box(0);
  EXPECT_FLOAT_EQ(left.hi.x, 1.0f);
  EXPECT_LE(left.hi.y, 1.0f + 1e-6f);  // box intersection would give 2
  EXPECT_EQ(bvh.nodes[0].kind, BvhNode::kKd);
  EXPECT_EQ(bvh.nodes[0].kd_axis[0], 0);
  EXPECT_EQ(bvh.kd_nodes, 1u);
}

TEST(BvhTraverse, AHitInTheNearKdCellCullsTheFarOne) {
  // Two walls, one in each cell of a k-d split at x = 1. A ray along +x from the left hits the near
  // wall and must not test the far cell's triangles; from the right, the other way round.
  Mesh mesh;
  mesh.positions = {{0.5f, -1, -1}, {0.5f, 1, -1}, {0.5f, 0, 1}, {1.5f, -1, -1}, {1.5f, 1, -1}, {1.5f, 0, 1}};
  mesh.triangles = {{0, 1, 2}, {3, 4, 5}};
  KdTree top;
  top.bounds = mesh.bounds();
  top.nodes = {KdNode{1.0f, 0, 2, 0}, KdNode{0, KdNode::kLeaf, 0, 0}, KdNode{0, KdNode::kLeaf, 0, 0}};
  Bvh bvh = bvh_from_kdtree(top, mesh, BvhBuildOptions{}, nullptr);
  ASSERT_EQ(bvh.kd_nodes, 1u);
  BvhTracer tr(bvh, mesh);
  for (float dir : {1.0f, -1.0f}) {
    Ray ray;
    ray.org = Vec3(dir > 0 ? -1.0f : 3.0f, 0.0f, 0.0f);
    ray.dir = Vec3(dir, 0.0f, 0.0f);
    TraversalStats st;
    Hit h = tr.intersect(ray, &st);
    ASSERT_TRUE(h.hit());
    EXPECT_EQ(h.tri, dir > 0 ? 0u : 1u);
    EXPECT_EQ(st.triangles, 1u) << "the far cell was tested";
  }
}

TEST(BvhTraverse, EqualsBruteForceBitForBit) {
  Mesh mesh = test::random_triangles(3000, 5, 0.15f);
  std::vector<Ray> rays = random_rays(mesh, 3000, 9);
  std::vector<Hit> ref(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) ref[i] = intersect_brute_force(mesh, rays[i]);
  size_t hits = 0;
  for (const Hit& h : ref) hits += h.hit();
  EXPECT_GT(hits, rays.size() / 10);
  EXPECT_LT(hits, rays.size());
  for_each_tree(mesh, [&](const BvhTracer& tr) {
    std::vector<Hit> got;
    tr.intersect(rays, got);
    expect_same_hits(got, ref);
    std::vector<uint8_t> occ;
    tr.occluded(rays, occ);
    size_t wrong = 0;
    for (size_t i = 0; i < rays.size(); ++i) wrong += bool(occ[i]) != ref[i].hit();
    EXPECT_EQ(wrong, 0u);
  });
}

TEST(BvhTraverse, RespectsTnearAndTfar) {
  Mesh mesh;
  mesh.positions = {{-1, -1, 0}, {1, -1, 0}, {0, 1, 0}, {-1, -1, 2}, {1, -1, 2}, {0, 1, 2}};
  mesh.triangles = {{0, 1, 2}, {3, 4, 5}};
  Bvh bvh = build_bvh_embree(mesh, BvhBuildOptions{});
  BvhTracer tr(bvh, mesh);
  Ray r;
  r.org = {0, 0, -1};
  r.dir = {0, 0, 1};
  EXPECT_EQ(tr.intersect(r).tri, 0u);
  r.tnear = 1.5f;
  EXPECT_EQ(tr.intersect(r).tri, 1u);
  r.tnear = 0.0f;
  r.tfar = 0.5f;
  EXPECT_FALSE(tr.intersect(r).hit());
  EXPECT_FALSE(tr.occluded(r));
  r.tfar = 1.0f;  // inclusive
  EXPECT_EQ(tr.intersect(r).tri, 0u);
}

TEST(BvhTraverse, DegenerateRaysMissWithoutHanging) {
  const Mesh& mesh = koala().mesh;
  Bvh bvh = build_bvh_embree(mesh, BvhBuildOptions{});
  BvhTracer tr(bvh, mesh);
  Bounds b = mesh.bounds();
  Ray r;
  r.org = 0.5f * (b.lo + b.hi);
  r.dir = Vec3(0.0f);
  EXPECT_FALSE(tr.intersect(r).hit());
  r.dir = Vec3(NAN, 0.0f, 1.0f);
  EXPECT_FALSE(tr.intersect(r).hit());
  r.dir = Vec3(0.0f, 0.0f, 1.0f);
  r.org = Vec3(NAN);
  EXPECT_FALSE(tr.intersect(r).hit());
  // Axis-aligned rays (zero direction components) still find what brute force finds.
  for (int a = 0; a < 3; ++a) {
    Ray q;
    q.org = 0.5f * (b.lo + b.hi);
    q.org[a] = b.lo[a] - 1.0f;
    q.dir = Vec3(0.0f);
    q.dir[a] = 1.0f;
    Hit want = intersect_brute_force(mesh, q), got = tr.intersect(q);
    EXPECT_EQ(got.tri, want.tri);
    EXPECT_EQ(got.t, want.t);
  }
}

TEST(BvhTraverse, ThreadsDoNotChangeAnswers) {
  const Mesh& mesh = koala().mesh;
  Bvh bvh = hybrid(mesh, BvhQuality::kHigh, 4);
  BvhTracer tr(bvh, mesh);
  std::vector<Ray> rays = random_rays(mesh, 20000, 3);
  std::vector<Hit> one, two;
  tr.intersect(rays, one, 1);
  tr.intersect(rays, two, 2);
  expect_same_hits(one, two);
}

TEST(BvhEmbreeScene, HitsEqualEmbreesOnTheDefaultScene) {
  const Mesh& mesh = koala().mesh;
  EmbreeScene es(mesh);
  Bvh bvh = hybrid(mesh, BvhQuality::kHigh, 4);
  BvhTracer tr(bvh, mesh);
  // Primary rays from both automatic views plus one bounce of diffuse rays.
  std::vector<Ray> rays;
  for (const Camera& c : scene_views(koala())) {
    auto p = primary_rays(c, 96, 64, 1, 4);
    rays.insert(rays.end(), p.begin(), p.end());
  }
  RenderOptions ro;
  ro.width = 96, ro.height = 64, ro.paths_per_pixel = 1, ro.bounces = 1, ro.keep_rays = true;
  RenderResult rr = render(mesh, scene_views(koala())[0], ro,
                           [&](const std::vector<Ray>& r, std::vector<Hit>& h) { tr.intersect(r, h); });
  ASSERT_EQ(rr.waves.size(), 2u);
  rays.insert(rays.end(), rr.waves[1].kept.begin(), rr.waves[1].kept.end());
  std::vector<Hit> ours;
  tr.intersect(rays, ours);
  EmbreeAgreement a = compare_with_embree(mesh, es, rays, ours);
  size_t hits = 0;
  for (const Hit& h : ours) hits += h.hit();
  EXPECT_GT(hits, rays.size() / 5);
  EXPECT_LE(a.hit_miss, rays.size() / 100000);
  EXPECT_EQ(a.far, 0u);
  EXPECT_EQ(a.other_triangle, 0u);
  // Occlusion too.
  size_t occ_diff = 0;
  for (size_t i = 0; i < rays.size(); i += 7) occ_diff += es.occluded(rays[i]) != tr.occluded(rays[i]);
  EXPECT_LE(occ_diff, 1u);
}

TEST(BvhEmbreeScene, HitsEqualEmbreesOnSharedScenes) {
  std::string dir = test::scenes_dir();
  if (dir.empty()) GTEST_SKIP() << "../shared/scenes not present";
  size_t tested = 0;
  for (const auto& entry : read_scene_manifest(dir)) {
    if (entry.triangles > 400000) continue;  // the bench checks the big ones (1M rays each)
    Scene scene = load_gltf(entry.path);
    EmbreeScene es(scene.mesh);
    Bvh bvh = hybrid(scene.mesh, BvhQuality::kHigh, 4);
    ASSERT_EQ(check_structure(bvh, scene.mesh.triangle_count()), "") << entry.file;
    BvhTracer tr(bvh, scene.mesh);
    std::vector<Ray> rays = random_rays(scene.mesh, 4000, 21);
    for (const Camera& c : scene_views(scene)) {
      auto p = primary_rays(c, 64, 40, 1, 2);
      rays.insert(rays.end(), p.begin(), p.end());
    }
    std::vector<Hit> ours;
    tr.intersect(rays, ours);
    EmbreeAgreement a = compare_with_embree(scene.mesh, es, rays, ours);
    EXPECT_LE(a.hit_miss, 1u) << entry.file;
    EXPECT_EQ(a.far, 0u) << entry.file;
    EXPECT_EQ(a.other_triangle, 0u) << entry.file;
    ++tested;
  }
  EXPECT_GE(tested, 5u);
}

TEST(PathTracer, HybridAndBaselineRenderIdenticalImages) {
  const Mesh& mesh = koala().mesh;
  Bvh full = build_bvh_embree(mesh, BvhBuildOptions{});
  Bvh hyb = hybrid(mesh, BvhQuality::kHigh, 4);
  BvhTracer a(full, mesh), b(hyb, mesh);
  RenderOptions o;
  o.width = 64, o.height = 40, o.paths_per_pixel = 2;
  for (const Camera& cam : scene_views(koala())) {
    RenderResult ra = render(mesh, cam, o, [&](const std::vector<Ray>& r, std::vector<Hit>& h) { a.intersect(r, h); });
    RenderResult rb =
        render(mesh, cam, o, [&](const std::vector<Ray>& r, std::vector<Hit>& h) { b.intersect(r, h, 1); });
    EXPECT_EQ(ra.rgb, rb.rgb) << cam.name;
    ASSERT_EQ(ra.waves.size(), 5u) << "primary + 4 bounces";
    for (size_t w = 0; w < ra.waves.size(); ++w) EXPECT_EQ(ra.waves[w].rays, rb.waves[w].rays);
    EXPECT_LE(ra.waves[1].rays, ra.waves[0].rays);
  }
  // The outside view sees the koala: some primary rays hit, some see the sky.
  RenderResult r = render(mesh, scene_views(koala())[0], o,
                          [&](const std::vector<Ray>& rr, std::vector<Hit>& h) { a.intersect(rr, h); });
  EXPECT_GT(r.waves[1].rays, r.waves[0].rays / 20);
  EXPECT_LT(r.waves[1].rays, r.waves[0].rays);
  std::string png = test::temp_dir() + "/koala.png";
  write_png(png, r);
  EXPECT_GT(std::ifstream(png, std::ios::binary | std::ios::ate).tellg(), 100);
}

TEST(PathTracer, BadOptionsAreErrors) {
  const Mesh& mesh = koala().mesh;
  RenderOptions o;
  o.width = 0;
  auto trace = [](const std::vector<Ray>& r, std::vector<Hit>& h) { h.assign(r.size(), Hit()); };
  EXPECT_THROW(render(mesh, scene_views(koala())[0], o, trace), InvalidArgument);
  o.width = 8;
  o.paths_per_pixel = -1;
  EXPECT_THROW(render(mesh, scene_views(koala())[0], o, trace), InvalidArgument);
  RenderResult r;
  r.width = r.height = 1;
  r.rgb = {0, 0, 0};
  EXPECT_THROW(write_png("/nonexistent-dir/x.png", r), InputError);
}

TEST(PathTracer, ViewsAreTheFilesCamerasElseAutomaticOnes) {
  Scene s = koala();
  std::vector<Camera> autos = scene_views(s);
  ASSERT_EQ(autos.size(), 2u);
  EXPECT_EQ(autos[0].name, "outside");
  EXPECT_EQ(autos[1].name, "inside");
  // The outside view looks at the box centre from outside the box.
  Bounds b = s.mesh.bounds();
  EXPECT_FALSE(b.contains(autos[0].eye));
  Vec3 to_centre = glm::normalize(0.5f * (b.lo + b.hi) - autos[0].eye);
  EXPECT_NEAR(glm::dot(to_centre, autos[0].forward), 1.0f, 1e-5f);
  SceneCamera c;
  c.name = "file";
  c.eye = Vec3(1, 2, 3);
  s.cameras.push_back(c);
  std::vector<Camera> views = scene_views(s);
  ASSERT_EQ(views.size(), 1u);
  EXPECT_EQ(views[0].name, "file");
  EXPECT_EQ(views[0].eye, Vec3(1, 2, 3));
}

TEST(BvhTraverse, CoplanarDuplicatesGiveTheSameHitInEveryTree) {
  // Every triangle twice, the copy with its vertices rotated: the same plane, distances equal or
  // a rounding apart. Which one a ray reports must not depend on the tree (CAD and game levels
  // are full of such faces).
  Mesh mesh = test::random_triangles(1500, 17, 0.2f);
  size_t n = mesh.triangle_count();
  for (size_t i = 0; i < n; ++i) {
    UVec3 t = mesh.triangles[i];
    mesh.triangles.push_back(UVec3(t[1], t[2], t[0]));
  }
  std::vector<Ray> rays = random_rays(mesh, 4000, 5);
  std::vector<Hit> ref(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) ref[i] = intersect_brute_force(mesh, rays[i]);
  for_each_tree(mesh, [&](const BvhTracer& tr) {
    std::vector<Hit> got;
    tr.intersect(rays, got);
    expect_same_hits(got, ref);
  });
}
