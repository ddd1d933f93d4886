// SPDX-License-Identifier: MIT
// One 64-bit hash for every place that needs one (the OpenCL program cache's keys and checksums,
// the fingerprint of a tree's primitives): 8-byte words through a multiply-xor mix, the tail byte
// by byte (FNV-1a). Fast enough for 12 MB in a few ms; not cryptographic.
#pragma once
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace nkd {

inline uint64_t hash_bytes(const void* data, size_t bytes, uint64_t seed) {
  const unsigned char* p = static_cast<const unsigned char*>(data);
  uint64_t h = seed;
  size_t i = 0;
  for (; i + 8 <= bytes; i += 8) {
    uint64_t w;
    std::memcpy(&w, p + i, 8);
    h = (h ^ w) * 0x9e3779b97f4a7c15ull;
    h ^= h >> 29;
  }
  for (; i < bytes; ++i) h = (h ^ p[i]) * 0x100000001b3ull;
  return h;
}

}  // namespace nkd
