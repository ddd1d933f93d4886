// SPDX-License-Identifier: MIT
// The kernels/*.cl and *.clh files embedded at build time (cmake/nkd_embed_kernels.cmake).
#pragma once
#include <string>
#include <vector>

namespace nkd::cl {

struct KernelSource {
  std::string name;    ///< file name, e.g. "tree_forward.cl"
  std::string source;  ///< its text, unchanged
};

const std::vector<KernelSource>& embedded_kernel_sources();

}  // namespace nkd::cl
