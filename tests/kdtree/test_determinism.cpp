// SPDX-License-Identifier: MIT
// Same inputs and seed, same tree, bit for bit (through the file format).
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>

#include "nkd/core/parallel.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/tree_file.h"
#include "nkd/kdtree/pipeline.h"
#include "test_support.h"

using namespace nkd;

namespace {
std::string bytes_of(const KdTree& t, const std::string& name) {
  std::string path = test::temp_dir() + "/" + name;
  save_tree(t, path);
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
Scene small_scene() {
  Scene s;
  s.mesh = test::random_triangles(2000, 21, 0.05f);
  return s;
}
}  // namespace

TEST(Determinism, SameSeedSameSamples) {
  Mesh m = test::random_triangles(100, 1);
  EXPECT_EQ(sample_surface_area_weighted(m, 5000, 9), sample_surface_area_weighted(m, 5000, 9));
  EXPECT_NE(sample_surface_area_weighted(m, 5000, 9), sample_surface_area_weighted(m, 5000, 10));
  set_thread_count(1);
  auto a = sample_triangles_uniform(m, 20000, 3);
  set_thread_count(3);
  auto b = sample_triangles_uniform(m, 20000, 3);
  set_thread_count(0);
  EXPECT_EQ(a, b);
}

TEST(Determinism, SameSeedSameTreeBitForBit) {
  Scene s = small_scene();
  for (Task task : {Task::kNn, Task::kRt}) {
    for (const char* builder : {"greedy", "binned", "oracle", "full"}) {
      BuildRequest r = make_request(task, parse_builder(builder));
      r.nn_points = 20000;
      r.depth = std::string(builder) == "oracle" ? 2 : -1;
      std::string a = bytes_of(run_build(s, r).tree, "a.nkdt");
      set_thread_count(1);
      std::string b = bytes_of(run_build(s, r).tree, "b.nkdt");
      set_thread_count(0);
      EXPECT_EQ(a, b) << to_string(task) << " " << builder;
      if (task == Task::kRt && std::string(builder) == "full") continue;  // no samples: seed-free
      r.seed = 2;
      EXPECT_NE(a, bytes_of(run_build(s, r).tree, "c.nkdt")) << "a different seed should change the tree";
    }
  }
}
