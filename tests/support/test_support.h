// SPDX-License-Identifier: MIT
// Shared test helpers: point generators, a tiny glTF writer for fixtures the tests make themselves,
// tree validity checks, and the shared-scenes folder.
#pragma once
#include <gtest/gtest.h>

#include <cstdint>
#include <string>

#include <vector>
#include "nkd/cl/context.h"
#include "nkd/neural/config.h"

#include "nkd/core/rng.h"
#include "nkd/geometry/mesh.h"
#include "nkd/kdtree/kdtree.h"

namespace nkd::test {

std::vector<Vec3> random_points(size_t n, uint64_t seed, float lo = 0.0f, float hi = 1.0f);
/// Clustered Gaussian blobs, with some duplicates: a harder distribution than uniform.
std::vector<Vec3> clustered_points(size_t n, uint64_t seed);
Mesh random_triangles(size_t n, uint64_t seed, float size = 0.1f);

/// Folder of ../shared/scenes (NKD_SCENES overrides); empty when absent.
std::string scenes_dir();

/// The shared OpenCL context, or null when no device is available (tests then skip).
cl::Context* opencl_device();

/// Split parameters lambda for every node of levels 0..depth-1 of the expanded tree, uniform in
/// [lo, hi] (away from the clamp), drawn level by level from one mt19937_64 stream.
std::vector<std::vector<double>> random_lambdas(int depth, double lo, double hi, uint64_t seed);
/// kNN answers (row-major qs.size() x k ids and squared distances) against brute force over
/// `pts`: the first mismatch, or an empty string.
std::string check_knn(const std::vector<Vec3>& pts, const std::vector<Vec3>& qs, int k,
                      const std::vector<uint32_t>& ids, const std::vector<float>& dist2);
/// A writable temporary folder for this test binary.
std::string temp_dir();
/// `rel` under the source tree (NKD_SOURCE_DIR), so a test finds its data from any directory.
std::string source_path(const std::string& rel);

/// Minimal glTF JSON + binary buffer writer for test fixtures.
struct GltfFixture {
  std::string json;  ///< the glTF JSON, with "uri" of buffer 0 set to `bin_name` unless GLB
  std::vector<uint8_t> bin;
};
/// Writes `json` with buffer `bin` as a .glb file.
void write_glb(const std::string& path, const std::string& json, const std::vector<uint8_t>& bin);
void write_text(const std::string& path, const std::string& text);

/// Every point in exactly one leaf, inside that leaf's box; children inside parents; finite boxes.
/// Returns "" when valid.
std::string check_point_tree(const KdTree& t, const std::vector<Vec3>& pts);

}  // namespace nkd::test
