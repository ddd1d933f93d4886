// SPDX-License-Identifier: MIT
// Fuzz target: the .npy reader (points and rays).
#include "fuzz_input.h"
#include "nkd/io/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return nkd::fuzz::run(data, size, ".npy", [size](const std::string& p) {
    std::string note;
    nkd::load_npy_float32(p, (size & 1) ? 6 : 3, &note);
  });
}
