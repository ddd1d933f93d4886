// SPDX-License-Identifier: MIT
// The public facade (nkd/nkd.h, nkd/nkd_rt.h): answers against brute force, the CLI's choices
// (policy, check, report), devices and their programs, save/load, per-call threads, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "nkd/core/parallel.h"
#include "nkd/io/tree_file.h"
#include "nkd/neural/policy.h"
#include "nkd/nkd.h"
#include "nkd/nkd_rt.h"
#include "test_support.h"

using namespace nkd;

namespace {

std::vector<Vec3> slab(size_t n, uint64_t seed) {
  std::mt19937 rng{uint32_t(seed)};
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<Vec3> p(n);
  for (auto& x : p) x = Vec3(4 * u(rng), 2 * u(rng), 0.05f * u(rng));
  return p;
}

std::string temp(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("nkd_facade_" + std::to_string(::getpid()) + "_" + name)).string();
}

TreeOptions tree_options(const char* builder) {
  TreeOptions o;
  o.builder = parse_builder(builder);
  return o;
}

RayOptions ray_options(const char* builder) {
  RayOptions o;
  o.builder = parse_builder(builder);
  return o;
}

}  // namespace

TEST(Facade, EveryBuilderAnswersKnnAsBruteForce) {
  const auto pts = slab(20000, 1), qs = slab(300, 2);
  for (const char* b : {"neural", "greedy", "binned", "oracle", "full"}) {
    TreeOptions o;
    o.builder = parse_builder(b);
    o.depth = std::string(b) == "neural" ? 5 : std::string(b) == "oracle" ? 3 : -1;
    PointTree t(pts, o);
    std::vector<uint32_t> ids;
    std::vector<float> d2;
    t.knn(qs, 8, ids, d2);
    ASSERT_EQ(test::check_knn(pts, qs, 8, ids, d2), "") << b;
    const auto report = nlohmann::json::parse(t.report_json());
    EXPECT_EQ(report["final"]["nodes"].get<size_t>(), t.tree().nodes.size());
    EXPECT_TRUE(report["ms"].contains("build_with_setup"));
    if (std::string(b) == "neural") {
      EXPECT_TRUE(report["neural"]["used"].get<bool>());
      EXPECT_EQ(report["check"]["points"].get<size_t>(), kCheckPointsNn);  // the check, as nkd build
      EXPECT_FALSE(report["cost"].contains("radius") && report["cost"]["kind"] == "sah");
    }
  }
}

TEST(Facade, RadiusListsEqualRadiusCountsAndBruteForce) {
  const auto pts = slab(5000, 3), qs = slab(200, 4);
  PointTree t(pts, tree_options("greedy"));
  std::vector<uint64_t> off;
  std::vector<uint32_t> ids;
  std::vector<float> d2;
  t.radius(qs, 0.1f, off, ids, d2);
  const auto counts = t.radius_count(qs, 0.1f);
  ASSERT_EQ(off.size(), qs.size() + 1);
  for (size_t i = 0; i < qs.size(); ++i) {
    EXPECT_EQ(off[i + 1] - off[i], counts[i]);
    EXPECT_EQ(counts[i], brute_force_radius_count(pts, qs[i], 0.1f));
    for (uint64_t j = off[i] + 1; j < off[i + 1]; ++j) EXPECT_LE(d2[j - 1], d2[j]);
  }
  EXPECT_THROW(t.radius(qs, -1.0f, off, ids, d2), InvalidArgument);
}

TEST(Facade, PolicyDeclinesTheModelForFewPointsAndNeedsNoDevice) {
  const auto pts = slab(5000, 5);
  Device never("no-such-device");  // created lazily: a declined model never opens it
  PointTree t(pts, TreeOptions{}, &never);
  const auto r = nlohmann::json::parse(t.report_json());
  EXPECT_FALSE(r["neural"]["used"].get<bool>());
  EXPECT_FALSE(r["neural"].contains("device"));
  EXPECT_FALSE(r["neural"].contains("depth"));  // no depth for a top that was not inferred
  // The fallback is the greedy builder on every point, the same tree as builder "full".
  EXPECT_EQ(r["builder"], "full");
  PointTree full(pts, tree_options("full"));
  ASSERT_EQ(full.tree().nodes.size(), t.tree().nodes.size());
  for (size_t i = 0; i < t.tree().nodes.size(); ++i) EXPECT_EQ(full.tree().nodes[i].split, t.tree().nodes[i].split);
  EXPECT_THROW(never.context(), InvalidArgument);
}

TEST(Facade, ADeviceBuildsItsProgramsOnce) {
  const auto pts = slab(20000, 6);
  Device dev;
  TreeOptions o;
  o.depth = 5;
  PointTree a(pts, o, &dev);
  const int hits = dev.context().cache_hits(), misses = dev.context().cache_misses();
  PointTree b(pts, o, &dev);
  EXPECT_EQ(dev.context().cache_hits(), hits);
  EXPECT_EQ(dev.context().cache_misses(), misses);
  EXPECT_EQ(a.tree().nodes.size(), b.tree().nodes.size());
  for (size_t i = 0; i < a.tree().nodes.size(); ++i) EXPECT_EQ(a.tree().nodes[i].split, b.tree().nodes[i].split);
}

TEST(Facade, TheCheckPricingReachesTheBuild) {
  const auto pts = slab(40000, 8);
  TreeOptions o;
  o.depth = 5;
  o.check = 4096;
  PointTree expansion(pts, o);  // the default
  o.check_pricing = CheckPricing::kSample;
  PointTree sample(pts, o);
  const auto a = nlohmann::json::parse(sample.report_json())["check"];
  const auto b = nlohmann::json::parse(expansion.report_json())["check"];
  EXPECT_EQ(a["pricing"], "sample");
  EXPECT_EQ(b["pricing"], "expansion");
  EXPECT_EQ(b["points"].get<size_t>(), 4096u);
  // The expansion pricing estimates the final tree's normalised cost (ci N), the sample's its own
  // (ci 4096): several times apart here.
  EXPECT_LT(b["cost_greedy"].get<double>(), 0.5 * a["cost_greedy"].get<double>());
}

TEST(Facade, TheCheckOnEveryPointIsNeverAboveTheGreedyBuilder) {
  const auto pts = slab(30000, 9);
  TreeOptions o;
  o.depth = 4;
  o.check = kCheckEveryPoint;
  PointTree every(pts, o);
  TreeOptions g;
  g.builder = Builder::kFull;
  PointTree full(pts, g);
  const auto r = nlohmann::json::parse(every.report_json());
  EXPECT_EQ(r["check"]["points"].get<size_t>(), pts.size());  // the points it ran on, not the count asked for
  const double cost = r["final"]["cost"].get<double>();
  EXPECT_LE(cost, nlohmann::json::parse(full.report_json())["final"]["cost"].get<double>() * (1 + 1e-9));
  EXPECT_NEAR(cost, r["check"]["cost_kept"].get<double>(), 1e-9 * cost);
  o.check = static_cast<long long>(pts.size());  // the same as a count at the point count
  PointTree counted(pts, o);
  EXPECT_EQ(nlohmann::json::parse(counted.report_json())["final"], r["final"]);
}

TEST(Facade, SharedContextGivesTheSameTopAsItsOwn) {
  Device own;
  Device shared(own.context().context(), own.context().queue());  // retained, released with it
  EXPECT_EQ(shared.info().name, own.info().name);
  const auto samples = slab(2048, 7);
  Model m = Model::bundled(Task::kNn);
  KdTree a = m.infer_top(own, samples), b = m.infer_top(shared, samples);
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (size_t i = 0; i < a.nodes.size(); ++i) {
    EXPECT_EQ(a.nodes[i].axis, b.nodes[i].axis);
    EXPECT_EQ(a.nodes[i].split, b.nodes[i].split);
  }
  EXPECT_EQ(a.nodes.size(), size_t(63));
  EXPECT_THROW(Device(own.context().context(), nullptr), InvalidArgument);
}

TEST(Facade, SaveLoadRoundTripAndRefusal) {
  const auto pts = slab(3000, 8);
  PointTree t(pts, tree_options("full"));
  const std::string path = temp("t.nkdt");
  t.save(path);
  PointTree back = PointTree::load(pts, path);
  ASSERT_EQ(back.tree().nodes.size(), t.tree().nodes.size());
  auto other = pts;
  std::swap(other[0], other[1]);
  EXPECT_THROW(PointTree::load(other, path), InputError);
  EXPECT_THROW(PointTree::load(pts, temp("missing.nkdt")), InputError);
  std::filesystem::remove(path);
}

TEST(Facade, BadOptionsAndPointsThrow) {
  const auto pts = slab(100, 9);
  EXPECT_THROW(PointTree(pts, tree_options("fastest")), InvalidArgument);
  TreeOptions deep = tree_options("oracle");
  deep.depth = 9;
  EXPECT_THROW(PointTree(pts, deep), InvalidArgument);
  auto bad = pts;
  bad[7].y = std::nanf("");
  EXPECT_THROW(PointTree(bad, tree_options("greedy")), InputError);
  PointTree t(pts, tree_options("greedy"));
  std::vector<uint32_t> ids;
  std::vector<float> d2;
  EXPECT_THROW(t.knn(pts, kMaxK + 1, ids, d2), InvalidArgument);
  TreeOptions wrong;
  wrong.model = bundled_model_path("rt");
  wrong.depth = 4;
  EXPECT_THROW(PointTree(slab(2000, 1), wrong), InputError);
}

TEST(Facade, ScopedThreadsIsPerCallerAndInherited) {
  const int before = thread_count();
  std::atomic<int> seen{0};
  {
    ScopedThreads one(1);
    EXPECT_EQ(thread_count(), 1);
    std::thread other([&] { seen = thread_count(); });  // another caller keeps its own count
    other.join();
    parallel_for(100, 1, [&](size_t, size_t) { EXPECT_EQ(thread_count(), 1); });
  }
  EXPECT_EQ(seen.load(), before);
  EXPECT_EQ(thread_count(), before);
}

TEST(Facade, RaySceneAnswersAsBruteForceWithTheCallersIds) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Mesh mesh;
  for (uint32_t t = 0; t < 3000; ++t) {
    Vec3 c(u(rng), u(rng), u(rng));
    for (int k = 0; k < 3; ++k) mesh.positions.push_back(c + 0.05f * Vec3(u(rng), u(rng), u(rng)));
    mesh.triangles.emplace_back(3 * t, 3 * t + 1, 3 * t + 2);
  }
  mesh.triangles.emplace_back(0, 0, 1);  // zero area, not the last id: ids after it stay put
  mesh.triangles.emplace_back(3, 4, 5);
  std::vector<Ray> rays(1000);
  for (auto& r : rays) r.org = Vec3(u(rng), u(rng), -1.0f), r.dir = Vec3(0.2f * u(rng), 0.2f * u(rng), 1.0f);
  for (const char* b : {"neural", "full", "embree"}) {
    RayOptions o;
    o.builder = parse_builder(b);
    o.depth = std::string(b) == "neural" ? 4 : -1;
    RayScene s(mesh, o);
    std::vector<Hit> hits;
    std::vector<uint8_t> occ;
    s.intersect(rays, hits);
    s.occluded(rays, occ);
    size_t differ = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      Hit want = intersect_brute_force(mesh, rays[i]);
      // Ties: triangle 3001 duplicates triangle 1, the lower id wins in nkd's tracers.
      differ += want.hit() != hits[i].hit() || (std::string(b) != "embree" && want.tri != hits[i].tri);
      EXPECT_EQ(bool(occ[i]), hits[i].hit());
      EXPECT_NE(hits[i].tri, uint32_t(3000));
    }
    EXPECT_EQ(differ, 0u) << b;
    EXPECT_EQ(s.triangles(), mesh.triangle_count());
  }
  Mesh broken = mesh;
  broken.triangles.emplace_back(0, 1, 99999);
  EXPECT_THROW(RayScene(broken, ray_options("full")), InputError);
  for (double bad : {-0.5, 4.01, double(NAN)}) {
    RayOptions o = ray_options("full");
    o.split_capacity = bad;
    EXPECT_THROW(RayScene(mesh, o), InvalidArgument) << bad;
  }
  RayScene s(mesh, ray_options("full"));
  std::vector<Hit> hits;
  std::vector<Ray> far(1);
  far[0].org = Vec3(1e30f, 0, 0);
  EXPECT_THROW(s.intersect(far, hits), InvalidArgument);
}
