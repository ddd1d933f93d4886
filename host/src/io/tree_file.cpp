// SPDX-License-Identifier: MIT
#include "nkd/io/tree_file.h"

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "nkd/core/error.h"
#include "nkd/io/file.h"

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
// Version 2 follows the header with what the tree was built over (kdtree.h PrimFingerprint).
struct FingerprintBlock {
  uint64_t count;
  float lo[3], hi[3];
  uint64_t hash;
};
static_assert(sizeof(FingerprintBlock) == 40, "fingerprint layout");
}  // namespace

void save_tree(const KdTree& tree, const std::string& path, const PrimFingerprint& fp) {
  Header h{};
  std::memcpy(h.magic, kMagic, 4);
  h.version = kTreeFileVersion;
  h.kind = uint32_t(tree.kind);
  const Vec3 &lo = tree.bounds.lo, &hi = tree.bounds.hi;
  float b[6] = {lo.x, lo.y, lo.z, hi.x, hi.y, hi.z};
  std::memcpy(h.bounds, b, sizeof b);
  h.node_count = tree.nodes.size();
  h.index_count = tree.prim_indices.size();
  std::string out(reinterpret_cast<const char*>(&h), sizeof h);
  FingerprintBlock f{};
  f.count = fp.count;
  std::memcpy(f.lo, fp.lo, sizeof f.lo);
  std::memcpy(f.hi, fp.hi, sizeof f.hi);
  f.hash = fp.hash;
  out.append(reinterpret_cast<const char*>(&f), sizeof f);
  out.append(reinterpret_cast<const char*>(tree.nodes.data()), tree.nodes.size() * sizeof(KdNode));
  out.append(reinterpret_cast<const char*>(tree.prim_indices.data()), tree.prim_indices.size() * sizeof(uint32_t));
  write_file_atomic(path, out);
}

KdTree load_tree(const std::string& path, PrimFingerprint* fingerprint) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw InputError(path, "cannot open file");
  uint64_t size = uint64_t(f.tellg());
  f.seekg(0);
  Header h{};
  if (size < sizeof h || !f.read(reinterpret_cast<char*>(&h), sizeof h))
    throw InputError(path, "truncated header (" + std::to_string(size) + " bytes)");
  if (std::memcmp(h.magic, kMagic, 4) != 0) throw InputError(path, "not an nkd tree file (bad magic)");
  if (h.version != 1 && h.version != kTreeFileVersion)
    throw InputError(path, "tree file version " + std::to_string(h.version) + " not supported (expected 1 or " +
                               std::to_string(kTreeFileVersion) + ")");
  if (h.kind > 1) throw InputError(path, "unknown primitive kind " + std::to_string(h.kind));
  const uint64_t head = sizeof h + (h.version >= 2 ? sizeof(FingerprintBlock) : 0);
  // Counts bounded before they are multiplied, so the size check cannot wrap.
  if (h.node_count == 0 || h.node_count > (1ull << 32) || h.index_count > (1ull << 32) ||
      head + h.node_count * sizeof(KdNode) + h.index_count * 4 != size)
    throw InputError(path, "size mismatch: header says " + std::to_string(h.node_count) + " nodes and " +
                               std::to_string(h.index_count) + " indices, the file has " + std::to_string(size) +
                               " bytes");
  PrimFingerprint fp;
  if (h.version >= 2) {
    FingerprintBlock b{};
    f.read(reinterpret_cast<char*>(&b), sizeof b);
    fp.count = b.count;
    std::memcpy(fp.lo, b.lo, sizeof fp.lo);
    std::memcpy(fp.hi, b.hi, sizeof fp.hi);
    fp.hash = b.hash;
  }
  if (fingerprint) *fingerprint = fp;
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
  // A point tree references every point once: leaves disjoint and complete.
  if (problem.empty() && t.kind == PrimKind::kPoints) problem = check_point_indices(t, t.prim_indices.size());
  if (problem.empty() && fp.recorded() && t.kind == PrimKind::kTriangles)
    for (uint32_t id : t.prim_indices)
      if (id >= fp.count) {
        problem = "triangle index " + std::to_string(id) + " of " + std::to_string(fp.count);
        break;
      }
  if (!problem.empty()) throw InputError(path, "invalid tree: " + problem);
  return t;
}

void check_tree_fingerprint(const std::string& path, const PrimFingerprint& stored, const PrimFingerprint& actual,
                            const std::string& what) {
  if (!stored.recorded())
    throw InputError(
        path, "the file records no fingerprint of its points (version 1): cannot check it was built over " + what +
                  " (rebuild it, or pass --trust-tree)");
  if (!(stored == actual))
    throw InputError(path, "the tree was built over other points than " + what + " (tree: " + stored.describe() +
                               "; given: " + actual.describe() + "); pass --trust-tree to use it anyway");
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
