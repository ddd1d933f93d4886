// SPDX-License-Identifier: MIT
// Using an installed nkd from another project through its facade (nkd/nkd.h, nkd/nkd_rt.h): a
// k-d tree over a point array answering kNN, and a BVH over a mesh tracing rays, each checked
// against brute force. Exit 0 when every answer agrees.
#include <cstdio>
#include <random>
#include <vector>

#include "nkd/nkd.h"
#include "nkd/nkd_rt.h"

int main() {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);

  // Nearest neighbours: the neural hybrid (the bundled model; the policy picks the depth).
  std::vector<nkd::Vec3> points(400000), queries(1000);
  for (auto& p : points) p = nkd::Vec3(u(rng), u(rng), 0.1f * u(rng));
  for (auto& q : queries) q = nkd::Vec3(u(rng), u(rng), 0.1f * u(rng));
  nkd::PointTree tree(points);  // TreeOptions: builder (nkd::Builder::kNeural), model, depth, seed, threads ...
  std::vector<uint32_t> ids;
  std::vector<float> dist2;
  tree.knn(queries, 8, ids, dist2);
  size_t knn_wrong = 0;
  for (size_t i = 0; i < queries.size(); ++i) {
    nkd::Neighbor want[8];
    nkd::brute_force_knn(points, queries[i], 8, want);
    for (int k = 0; k < 8; ++k) knn_wrong += dist2[i * 8 + size_t(k)] != want[k].dist2;
  }
  std::printf("k-d tree: %zu points, %zu nodes; 8-NN of %zu queries: %zu wrong\n  %s\n", points.size(),
              tree.tree().nodes.size(), queries.size(), knn_wrong, tree.report_json().substr(0, 160).c_str());

  // Rays: a random triangle soup; the neural hybrid BVH (Embree builds each top leaf's BVH).
  nkd::Mesh mesh;
  for (uint32_t t = 0; t < 5000; ++t) {
    nkd::Vec3 c(u(rng), u(rng), u(rng));
    for (int k = 0; k < 3; ++k) mesh.positions.push_back(c + 0.05f * nkd::Vec3(u(rng), u(rng), u(rng)));
    mesh.triangles.emplace_back(3 * t, 3 * t + 1, 3 * t + 2);
  }
  nkd::RayScene scene(mesh);
  std::vector<nkd::Ray> rays(2000);
  for (auto& r : rays) r.org = nkd::Vec3(u(rng), u(rng), -1.0f), r.dir = nkd::Vec3(0.2f * u(rng), 0.2f * u(rng), 1.0f);
  std::vector<nkd::Hit> hits;
  scene.intersect(rays, hits);
  size_t ray_wrong = 0, hit_count = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    nkd::Hit want = nkd::intersect_brute_force(mesh, rays[i]);
    ray_wrong += want.tri != hits[i].tri || want.t != hits[i].t;
    hit_count += hits[i].hit();
  }
  std::printf("BVH: %zu triangles; %zu rays, %zu hits, %zu differ from brute force\n  %s\n", mesh.triangle_count(),
              rays.size(), hit_count, ray_wrong, scene.report_json().substr(0, 160).c_str());
  return knn_wrong == 0 && ray_wrong == 0 ? 0 : 1;
}
