// SPDX-License-Identifier: MIT
// Deterministic random numbers: the same seed gives the same stream on every platform and
// standard library (std:: distributions are implementation-defined, so they are not used).
#pragma once
#include <cstdint>

namespace nkd {

/// SplitMix64 seeding + xoshiro256** stream; uniform() returns doubles in [0, 1) with 53 bits.
class Rng {
 public:
  explicit Rng(uint64_t seed) {
    uint64_t x = seed;
    for (auto& s : s_) s = splitmix(x);
  }
  uint64_t next_u64() {
    const uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  double uniform() { return double(next_u64() >> 11) * 0x1.0p-53; }
  /// Uniform integer in [0, n) by Lemire's multiply-shift (n > 0), bias below 2^-32 for n < 2^32.
  uint64_t below(uint64_t n) { return uint64_t((__uint128_t(next_u64()) * n) >> 64); }
  /// A derived generator for stream `k` (independent substreams for parallel work).
  Rng fork(uint64_t k) const { return Rng(s_[0] ^ (0x9E3779B97F4A7C15ull * (k + 1))); }

 private:
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  static uint64_t splitmix(uint64_t& x) {
    uint64_t z = (x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  uint64_t s_[4];
};

}  // namespace nkd
