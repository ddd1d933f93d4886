// SPDX-License-Identifier: MIT
#include "test_support.h"

#include "nkd/query/point_index.h"

#include "nkd/io/scenes.h"
#include "nkd/neural/shapes.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "nkd/core/bbox.h"

namespace nkd::test {

std::vector<Vec3> random_points(size_t n, uint64_t seed, float lo, float hi) {
  Rng rng(seed);
  std::vector<Vec3> p(n);
  for (auto& v : p)
    for (int a = 0; a < 3; ++a) v[a] = lo + float(rng.uniform()) * (hi - lo);
  return p;
}

std::vector<Vec3> clustered_points(size_t n, uint64_t seed) {
  Rng rng(seed);
  std::vector<Vec3> centres = random_points(5, seed + 1);
  std::vector<Vec3> p(n);
  for (size_t i = 0; i < n; ++i) {
    if (i > 0 && rng.uniform() < 0.05) {
      p[i] = p[rng.below(i)];  // exact duplicates
      continue;
    }
    const Vec3& c = centres[rng.below(centres.size())];
    for (int a = 0; a < 3; ++a) {
      // Box-Muller normal, sigma 0.03
      double u1 = std::max(1e-12, rng.uniform()), u2 = rng.uniform();
      p[i][a] = c[a] + float(0.03 * std::sqrt(-2 * std::log(u1)) * std::cos(6.283185307179586 * u2));
    }
  }
  return p;
}

Mesh random_triangles(size_t n, uint64_t seed, float size) {
  Rng rng(seed);
  Mesh m;
  for (size_t t = 0; t < n; ++t) {
    Vec3 c(float(rng.uniform()), float(rng.uniform()), float(rng.uniform()));
    for (int k = 0; k < 3; ++k)
      m.positions.push_back(
          c + size * Vec3(float(rng.uniform() - 0.5), float(rng.uniform() - 0.5), float(rng.uniform() - 0.5)));
    m.triangles.emplace_back(uint32_t(3 * t), uint32_t(3 * t + 1), uint32_t(3 * t + 2));
  }
  return m;
}

std::string scenes_dir() { return shared_scenes_dir(); }

cl::Context* opencl_device() {
  try {
    return &cl::Context::shared();
  } catch (const std::exception&) {
    return nullptr;
  }
}

std::vector<std::vector<double>> random_lambdas(int depth, double lo, double hi, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  std::vector<std::vector<double>> lam(static_cast<size_t>(depth));
  for (int k = 0; k < depth; ++k) {
    lam[size_t(k)].resize(level_nodes(k) * 3);
    for (double& x : lam[size_t(k)]) x = u(rng);
  }
  return lam;
}

std::string source_path(const std::string& rel) { return std::string(NKD_SOURCE_DIR) + "/" + rel; }

std::string check_knn(const std::vector<Vec3>& pts, const std::vector<Vec3>& qs, int k,
                      const std::vector<uint32_t>& ids, const std::vector<float>& dist2) {
  std::vector<Neighbor> want(static_cast<size_t>(k));
  for (size_t i = 0; i < qs.size(); ++i) {
    const size_t got = brute_force_knn(pts, qs[i], k, want.data());
    for (size_t j = 0; j < got; ++j)
      if (ids[i * size_t(k) + j] != want[j].index || dist2[i * size_t(k) + j] != want[j].dist2)
        return "query " + std::to_string(i) + " neighbour " + std::to_string(j) + ": index " +
               std::to_string(ids[i * size_t(k) + j]) + ", brute force " + std::to_string(want[j].index);
  }
  return "";
}

std::string temp_dir() {
  auto d = std::filesystem::temp_directory_path() / ("nkd_tests_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d.string();
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

void write_glb(const std::string& path, const std::string& json_in, const std::vector<uint8_t>& bin_in) {
  std::string json = json_in;
  while (json.size() % 4) json += ' ';
  std::vector<uint8_t> bin = bin_in;
  while (bin.size() % 4) bin.push_back(0);
  auto u32 = [](std::ofstream& f, uint32_t v) { f.write(reinterpret_cast<const char*>(&v), 4); };
  std::ofstream f(path, std::ios::binary);
  uint32_t total = 12 + 8 + uint32_t(json.size()) + (bin.empty() ? 0 : 8 + uint32_t(bin.size()));
  f.write("glTF", 4);
  u32(f, 2);
  u32(f, total);
  u32(f, uint32_t(json.size()));
  f.write("JSON", 4);
  f.write(json.data(), std::streamsize(json.size()));
  if (!bin.empty()) {
    u32(f, uint32_t(bin.size()));
    f.write("BIN\0", 4);
    f.write(reinterpret_cast<const char*>(bin.data()), std::streamsize(bin.size()));
  }
}

std::string check_point_tree(const KdTree& t, const std::vector<Vec3>& pts) {
  std::string s = check_structure(t);
  if (!s.empty()) return s;
  auto boxes = t.node_bounds();
  for (size_t i = 0; i < boxes.size(); ++i) {
    if (!boxes[i].is_finite()) return "node " + std::to_string(i) + ": non-finite box";
    if (!t.nodes[i].is_leaf()) {
      if (!boxes[i].contains(boxes[i + 1]) || !boxes[i].contains(boxes[t.nodes[i].right()]))
        return "node " + std::to_string(i) + ": child outside parent";
    }
  }
  std::vector<int> seen(pts.size(), 0);
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    const KdNode& n = t.nodes[i];
    if (!n.is_leaf()) continue;
    for (uint32_t k = n.first(); k < n.first() + n.count(); ++k) {
      uint32_t id = t.prim_indices[k];
      if (id >= pts.size()) return "leaf " + std::to_string(i) + ": index out of range";
      ++seen[id];
      if (!boxes[i].contains(pts[id])) {
        std::ostringstream os;
        os << "point " << id << " outside its leaf " << i;
        return os.str();
      }
    }
  }
  for (size_t i = 0; i < pts.size(); ++i)
    if (seen[i] != 1) return "point " + std::to_string(i) + " in " + std::to_string(seen[i]) + " leaves";
  return "";
}

}  // namespace nkd::test
