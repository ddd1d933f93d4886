// SPDX-License-Identifier: MIT
#include "nkd/io/tree_file.h"

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "nkd/core/error.h"

namespace nkd {
namespace {
constexpr char kMagic[4] = {'N', 'K', 'D', 'T'};

struct Header {
  char magic[4];
  uint32_t version;
  uint32_t kind;
  uint32_t reserved;
  float bounds[6];
  uint64_t node_count;
  uint64_t index_count;
};
static_assert(sizeof(Header) == 56, "header layout");
}  // namespace

void save_tree(const KdTree& tree, const std::string& path) {
  std::ofstream f(path, std::ios::binary);
  if (!f) throw InputError(path, "cannot open for writing");
  Header h{};
  std::memcpy(h.magic, kMagic, 4);
  h.version = kTreeFileVersion;
  h.kind = uint32_t(tree.kind);
  const Vec3 &lo = tree.bounds.lo, &hi = tree.bounds.hi;
  float b[6] = {lo.x, lo.y, lo.z, hi.x, hi.y, hi.z};
  std::memcpy(h.bounds, b, sizeof b);
  h.node_count = tree.nodes.size();
  h.index_count = tree.prim_indices.size();
  f.write(reinterpret_cast<const char*>(&h), sizeof h);
  f.write(reinterpret_cast<const char*>(tree.nodes.data()), std::streamsize(tree.nodes.size() * sizeof(KdNode)));
  f.write(reinterpret_cast<const char*>(tree.prim_indices.data()),
          std::streamsize(tree.prim_indices.size() * sizeof(uint32_t)));
  if (!f) throw InputError(path, "write failed");
}

KdTree load_tree(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw InputError(path, "cannot open file");
  uint64_t size = uint64_t(f.tellg());
  f.seekg(0);
  Header h{};
  if (size < sizeof h || !f.read(reinterpret_cast<char*>(&h), sizeof h))
    throw InputError(path, "truncated header (" + std::to_string(size) + " bytes)");
  if (std::memcmp(h.magic, kMagic, 4) != 0) throw InputError(path, "not an nkd tree file (bad magic)");
  if (h.version != kTreeFileVersion)
    throw InputError(path, "tree file version " + std::to_string(h.version) + " not supported (expected " +
                               std::to_string(kTreeFileVersion) + ")");
  if (h.kind > 1) throw InputError(path, "unknown primitive kind " + std::to_string(h.kind));
  uint64_t need = sizeof h + h.node_count * sizeof(KdNode) + h.index_count * 4;
  if (h.node_count == 0 || h.node_count > (1ull << 32) || h.index_count > (1ull << 32) || need != size)
    throw InputError(path, "size mismatch: header says " + std::to_string(h.node_count) + " nodes and " +
                               std::to_string(h.index_count) + " indices (" + std::to_string(need) +
                               " bytes), file has " + std::to_string(size));
  KdTree t;
  t.kind = PrimKind(h.kind);
  t.bounds.lo = Vec3(h.bounds[0], h.bounds[1], h.bounds[2]);
  t.bounds.hi = Vec3(h.bounds[3], h.bounds[4], h.bounds[5]);
  t.nodes.resize(h.node_count);
  t.prim_indices.resize(h.index_count);
  f.read(reinterpret_cast<char*>(t.nodes.data()), std::streamsize(h.node_count * sizeof(KdNode)));
  f.read(reinterpret_cast<char*>(t.prim_indices.data()), std::streamsize(h.index_count * 4));
  if (!f) throw InputError(path, "read failed");
  if (!t.bounds.is_finite()) throw InputError(path, "non-finite root bounds");
  std::string problem = check_structure(t);
  if (!problem.empty()) throw InputError(path, "invalid tree: " + problem);
  return t;
}

std::string tree_to_json(const KdTree& tree) {
  using nlohmann::json;
  auto boxes = tree.node_bounds();
  auto vec = [](const Vec3& v) { return json::array({v.x, v.y, v.z}); };
  json nodes = json::array();
  for (size_t i = 0; i < tree.nodes.size(); ++i) {
    const KdNode& n = tree.nodes[i];
    json j = {{"id", i}, {"lo", vec(boxes[i].lo)}, {"hi", vec(boxes[i].hi)}};
    if (n.is_leaf()) {
      j["leaf"] = true;
      j["first"] = n.first();
      j["count"] = n.count();
    } else {
      j["axis"] = n.axis;
      j["split"] = n.split;
      j["left"] = i + 1;
      j["right"] = n.right();
    }
    nodes.push_back(j);
  }
  json out = {{"format", "nkd-tree-json"},
              {"version", kTreeFileVersion},
              {"kind", tree.kind == PrimKind::kPoints ? "points" : "triangles"},
              {"bounds", {{"lo", vec(tree.bounds.lo)}, {"hi", vec(tree.bounds.hi)}}},
              {"nodes", nodes},
              {"prim_indices", tree.prim_indices}};
  return out.dump(1);
}

}  // namespace nkd
