// SPDX-License-Identifier: MIT
#include "dataset.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nkd/core/error.h"
#include "nkd/core/rng.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/io/json_int.h"
#include "nkd/kdtree/build_greedy.h"

namespace nkd::train {

TrainConfig load_train_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open trainer config");
  std::stringstream ss;
  ss << in.rdbuf();
  TrainConfig c;
  c.json = ss.str();
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(c.json);
  } catch (const std::exception& e) {
    throw InputError(path, std::string("malformed JSON: ") + e.what());
  }
  try {
    c.task = j.value("task", c.task);
    c.train_scenes = j.at("train_scenes").get<std::vector<std::string>>();
    c.test_scenes = j.value("test_scenes", c.test_scenes);
    c.scene_points = json_int(j, "scene_points", c.scene_points);
    c.dataset_depth = json_int(j, "dataset_depth", c.dataset_depth);
    c.samples = json_int(j, "samples", c.samples);
    c.rotations = json_int(j, "rotations", c.rotations);
    c.batch = json_int(j, "batch", c.batch);
    c.lr = j.value("lr", c.lr);
    c.steps = json_int(j, "steps", c.steps);
    c.eval_every = json_int(j, "eval_every", c.eval_every);
  } catch (const std::exception& e) {
    throw InputError(path, std::string("bad field: ") + e.what());
  }
  c.model = neural_config_from_json(j.value("model", nlohmann::json::object()).dump(), path);
  auto bad = [&](const std::string& what) { throw InputError(path, what); };
  if (c.task != "nn" && c.task != "rt") bad("task '" + c.task + "' (expected nn or rt)");
  if (c.train_scenes.empty()) bad("train_scenes is empty");
  if (c.dataset_depth < 1 || c.dataset_depth > 8) bad("dataset_depth outside [1, 8]");
  if (c.samples < 16 || c.samples > 65536) bad("samples outside [16, 65536]");
  if (c.batch < 1 || c.batch > 4096) bad("batch outside [1, 4096]");
  if (!(c.lr > 0) || c.lr > 1) bad("lr outside (0, 1]");
  if (c.steps < 0) bad("steps negative");
  if (c.rotations < 0 || c.rotations > 16) bad("rotations outside [0, 16]");
  if (c.eval_every < 1) bad("eval_every must be >= 1");
  if ((c.task == "nn") != (c.model.cost.kind == CostKind::kVvh))
    bad("task " + c.task + " with cost " + to_string(c.model.cost.kind) + " (nn trains VVH, rt trains SAH)");
  return c;
}

void to_cloud(const std::vector<Vec3>& world, Cloud& cloud, Box6& root) {
  Bounds b = bounds_of(world);
  RootTransform rt = RootTransform::fit(b);
  cloud.resize(world.size());
  for (size_t i = 0; i < world.size(); ++i) {
    Vec3 q = rt.to_root(world[i]);
    cloud[i] = {q.x, q.y, q.z};
  }
  Vec3 lo = rt.to_root(b.lo), hi = rt.to_root(b.hi);
  root = {lo.x, lo.y, lo.z, hi.x, hi.y, hi.z};
}

namespace {

// A uniformly random rotation (unit quaternion from three uniforms, Shoemake).
glm::mat3 random_rotation(Rng& rng) {
  double u1 = rng.uniform(), u2 = rng.uniform() * 2 * M_PI, u3 = rng.uniform() * 2 * M_PI;
  double a = std::sqrt(1 - u1), b = std::sqrt(u1);
  double x = a * std::sin(u2), y = a * std::cos(u2), z = b * std::sin(u3), w = b * std::cos(u3);
  return glm::mat3(float(1 - 2 * (y * y + z * z)), float(2 * (x * y + z * w)), float(2 * (x * z - y * w)),
                   float(2 * (x * y - z * w)), float(1 - 2 * (x * x + z * z)), float(2 * (y * z + x * w)),
                   float(2 * (x * z + y * w)), float(2 * (y * z - x * w)), float(1 - 2 * (x * x + y * y)));
}

void add_cloud(CloudSet& set, const std::vector<Vec3>& pts, const std::string& name) {
  Cloud c;
  Box6 r;
  to_cloud(pts, c, r);
  set.clouds.push_back(std::move(c));
  set.roots.push_back(r);
  set.names.push_back(name);
}

}  // namespace

Dataset build_dataset(const TrainConfig& cfg, const std::string& dir, uint64_t seed, bool verbose) {
  Dataset ds;
  Rng rng(seed);
  auto one_scene = [&](const std::string& file, bool training) {
    Scene scene = load_gltf(dir + "/" + file);
    uint64_t s = rng.next_u64();
    std::vector<Vec3> pts = cfg.task == "nn" ? sample_surface_area_weighted(scene.mesh, cfg.scene_points, s)
                                             : sample_triangles_uniform(scene.mesh, cfg.scene_points, s);
    // The whole scene: a test cloud for every scene.
    add_cloud(ds.test, subsample(pts, std::min(cfg.samples, pts.size()), rng.next_u64()), file + ":root");
    // A shallow greedy tree; every node but the root gives a cloud (its points are a contiguous
    // range of prim_indices in the pre-order layout).
    GreedyOptions g;
    g.max_depth = cfg.dataset_depth;
    g.complete = true;
    KdTree t = build_greedy_points(pts, cfg.model.cost, g);
    const std::vector<PrimRange> range = node_prim_ranges(t);
    CloudSet& set = training ? ds.train : ds.test;
    size_t made = 0;
    for (size_t i = 1; i < t.nodes.size(); ++i) {
      const size_t b = range[i].begin, e = range[i].end;
      if (e - b < cfg.samples / 8) continue;  // too few points to describe the node
      std::vector<Vec3> node(e - b);
      for (size_t j = b; j < e; ++j) node[j - b] = pts[t.prim_indices[j]];
      // M uniform draws (with replacement when the node holds fewer than M points).
      std::vector<Vec3> cloud(cfg.samples);
      if (node.size() >= cfg.samples) {
        cloud = subsample(node, cfg.samples, rng.next_u64());
      } else {
        for (Vec3& q : cloud) q = node[rng.below(node.size())];
      }
      std::string name = file + ":" + std::to_string(i);
      add_cloud(set, cloud, name);
      for (int r = 0; r < cfg.rotations; ++r) {
        glm::mat3 rot = random_rotation(rng);
        Vec3 c0 = 0.5f * (bounds_of(cloud).lo + bounds_of(cloud).hi);
        std::vector<Vec3> rc(cloud.size());
        for (size_t j = 0; j < cloud.size(); ++j) rc[j] = rot * (cloud[j] - c0) + c0;
        add_cloud(set, rc, name + ":rot" + std::to_string(r));
      }
      ++made;
    }
    if (verbose) std::fprintf(stderr, "dataset: %s: %zu nodes%s\n", file.c_str(), made, training ? "" : " (test)");
  };
  for (const std::string& f : cfg.train_scenes) one_scene(f, true);
  for (const std::string& f : cfg.test_scenes) one_scene(f, false);
  if (ds.train.clouds.empty()) throw InvalidArgument("dataset: no training clouds");
  return ds;
}

void split_validation(Dataset& ds, double fraction) {
  if (!(fraction > 0)) return;
  if (fraction >= 1) throw InvalidArgument("validation fraction must be in (0, 1)");
  // A cloud's node is its name without the ":rotK" suffix (scene:node).
  auto node_of = [](const std::string& name) {
    size_t at = name.rfind(":rot");
    return at == std::string::npos ? name : name.substr(0, at);
  };
  auto fnv = [](const std::string& s) {
    uint64_t h = 1469598103934665603ull;
    for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
    return h;
  };
  std::vector<std::string> nodes;
  for (const std::string& n : ds.train.names)
    if (nodes.empty() || nodes.back() != node_of(n)) nodes.push_back(node_of(n));
  if (nodes.size() < 2) throw InvalidArgument("validation split: the dataset has fewer than 2 training nodes");
  std::sort(nodes.begin(), nodes.end(), [&](const std::string& a, const std::string& b) {
    return std::make_pair(fnv(a), a) < std::make_pair(fnv(b), b);
  });
  size_t v = std::clamp<size_t>(size_t(std::lround(fraction * double(nodes.size()))), 1, nodes.size() - 1);
  std::vector<std::string> held(nodes.begin(), nodes.begin() + long(v));
  std::sort(held.begin(), held.end());
  CloudSet train;
  for (size_t i = 0; i < ds.train.clouds.size(); ++i) {
    CloudSet& to = std::binary_search(held.begin(), held.end(), node_of(ds.train.names[i])) ? ds.val : train;
    to.clouds.push_back(std::move(ds.train.clouds[i]));
    to.roots.push_back(ds.train.roots[i]);
    to.names.push_back(ds.train.names[i]);
  }
  ds.train = std::move(train);
}

}  // namespace nkd::train
