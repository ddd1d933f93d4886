// SPDX-License-Identifier: MIT
// Fuzz target: the glTF / GLB loader (our container, JSON and accessor checks, then tinygltf).
#include "fuzz_input.h"
#include "nkd/io/gltf.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return nkd::fuzz::run(data, size, ".glb", [](const std::string& p) { nkd::load_gltf(p); });
}
