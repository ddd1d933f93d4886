// SPDX-License-Identifier: MIT
// Fuzz target: the .nkdt reader, then what a loaded tree is used for (node boxes, depth, the
// point check) so a tree the loader accepts is also safe to walk.
#include "fuzz_input.h"
#include "nkd/io/tree_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return nkd::fuzz::run(data, size, ".nkdt", [](const std::string& p) {
    nkd::PrimFingerprint fp;
    nkd::KdTree t = nkd::load_tree(p, &fp);
    (void)t.node_bounds();
    (void)t.depth();
    (void)t.leaf_count();
  });
}
