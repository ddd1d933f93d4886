// SPDX-License-Identifier: MIT
// The .nkdt k-d tree file (docs/FORMATS.md): little-endian, versioned, every field checked on load.
#pragma once
#include <string>

#include "nkd/kdtree/kdtree.h"

namespace nkd {

constexpr uint32_t kTreeFileVersion = 2;

/// Writes `tree` to `path` atomically with what it was built over (`fp`; a default one records
/// nothing); throws InputError when the file cannot be written.
void save_tree(const KdTree& tree, const std::string& path, const PrimFingerprint& fp = {});

/// Reads a tree written by save_tree (version 1 or 2); throws InputError naming the problem for
/// bad magic, an unsupported version, truncation, a structurally invalid tree, or a point tree
/// whose leaves overlap, leave gaps or reference a point twice. `fingerprint`: what the file
/// records (not recorded for version 1).
KdTree load_tree(const std::string& path, PrimFingerprint* fingerprint = nullptr);

/// Throws InputError(path) unless `stored` is recorded and equals `actual` (`what` names the
/// primitives given, for the message).
void check_tree_fingerprint(const std::string& path, const PrimFingerprint& stored, const PrimFingerprint& actual,
                            const std::string& what);

/// JSON text of a tree (for small trees: every node with its box).
std::string tree_to_json(const KdTree& tree);

}  // namespace nkd
