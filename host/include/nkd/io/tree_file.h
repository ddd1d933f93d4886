// SPDX-License-Identifier: MIT
// The .nkdt k-d tree file (docs/FORMATS.md): little-endian, versioned, every field checked on load.
#pragma once
#include <string>

#include "nkd/kdtree/kdtree.h"

namespace nkd {

constexpr uint32_t kTreeFileVersion = 1;

/// Writes `tree` to `path`; throws InputError when the file cannot be written.
void save_tree(const KdTree& tree, const std::string& path);

/// Reads a tree written by save_tree; throws InputError naming the problem for bad magic, an
/// unsupported version, truncation, or a structurally invalid tree.
KdTree load_tree(const std::string& path);

/// JSON text of a tree (for small trees: every node with its box).
std::string tree_to_json(const KdTree& tree);

}  // namespace nkd
