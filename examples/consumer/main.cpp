// SPDX-License-Identifier: MIT
// Using an installed nkd from another project: a k-d tree over a point array answering kNN, and a
// BVH over a mesh tracing rays, each checked against brute force. Exit 0 when every answer agrees.
#include <cstdio>
#include <random>
#include <vector>

#include "nkd/bvh/pipeline.h"
#include "nkd/bvh/traverse.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/query/point_index.h"

int main() {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);

  // Nearest neighbours: the greedy VVH tree (fast split search, leaves of 16 points).
  std::vector<nkd::Vec3> points(200000), queries(1000);
  for (auto& p : points) p = nkd::Vec3(u(rng), u(rng), 0.1f * u(rng));
  for (auto& q : queries) q = nkd::Vec3(u(rng), u(rng), 0.1f * u(rng));
  nkd::BuildReport built = nkd::run_build_points(points, nkd::make_request(nkd::Task::kNn, "full"));
  nkd::PointIndex index(built.tree, points);
  std::vector<uint32_t> ids;
  std::vector<float> dist2;
  index.knn_batch(queries, 8, ids, dist2);
  size_t knn_wrong = 0;
  for (size_t i = 0; i < queries.size(); ++i) {
    nkd::Neighbor want[8];
    nkd::brute_force_knn(points, queries[i], 8, want);
    for (int k = 0; k < 8; ++k) knn_wrong += dist2[i * 8 + size_t(k)] != want[k].dist2;
  }
  std::printf("k-d tree: %zu points, %zu nodes, VVH cost %.4g; 8-NN of %zu queries: %zu wrong\n", points.size(),
              built.nodes, built.final_cost, queries.size(), knn_wrong);

  // Rays: a random triangle soup, the BVH built by Embree into nkd's layout, traced by nkd.
  nkd::Mesh mesh;
  for (uint32_t t = 0; t < 5000; ++t) {
    nkd::Vec3 c(u(rng), u(rng), u(rng));
    for (int k = 0; k < 3; ++k) mesh.positions.push_back(c + 0.05f * nkd::Vec3(u(rng), u(rng), u(rng)));
    mesh.triangles.emplace_back(3 * t, 3 * t + 1, 3 * t + 2);
  }
  nkd::RtBuildRequest rt;
  rt.builder = "full";
  nkd::RtBuildReport bvh = nkd::build_rt(mesh, rt);
  nkd::BvhTracer tracer(bvh.bvh, mesh);
  std::vector<nkd::Ray> rays(2000);
  for (auto& r : rays) r.org = nkd::Vec3(u(rng), u(rng), -1.0f), r.dir = nkd::Vec3(0.2f * u(rng), 0.2f * u(rng), 1.0f);
  std::vector<nkd::Hit> hits;
  tracer.intersect(rays, hits);
  size_t ray_wrong = 0, hit_count = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    nkd::Hit want = nkd::intersect_brute_force(mesh, rays[i]);
    ray_wrong += want.tri != hits[i].tri || want.t != hits[i].t;
    hit_count += hits[i].hit();
  }
  std::printf("BVH: %zu triangles, SAH cost %.4g; %zu rays, %zu hits, %zu differ from brute force\n",
              mesh.triangle_count(), bvh.cost.normalised, rays.size(), hit_count, ray_wrong);
  return knn_wrong == 0 && ray_wrong == 0 ? 0 : 1;
}
