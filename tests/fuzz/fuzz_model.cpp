// SPDX-License-Identifier: MIT
// Fuzz target: the .nkdm model reader (the container shared with .nkdc checkpoints, the JSON
// config and its validation, the parameter block).
#include "fuzz_input.h"
#include "nkd/neural/model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return nkd::fuzz::run(data, size, ".nkdm",
                        [size](const std::string& p) { nkd::load_model(p, (size & 1) ? "rt" : "nn"); });
}
