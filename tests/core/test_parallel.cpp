// SPDX-License-Identifier: MIT
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <vector>

#include "nkd/core/parallel.h"
#include "nkd/core/rng.h"

namespace nkd {
namespace {
// stable_scatter places every item where a stable sort by key puts it, for any chunking and
// thread count, and returns each key's first slot.
TEST(StableScatter, EqualsAStableSortByKeyForAnyChunksAndThreads) {
  const size_t n = 100000, keys = 37;
  Rng rng(5);
  std::vector<uint32_t> key(n);
  for (uint32_t& k : key) k = uint32_t(rng.uniform() * keys) % keys;
  std::vector<uint32_t> ref(n);
  std::iota(ref.begin(), ref.end(), 0u);
  std::stable_sort(ref.begin(), ref.end(), [&](uint32_t a, uint32_t b) { return key[a] < key[b]; });
  for (size_t chunks : {size_t(1), size_t(3), size_t(64)})
    for (int threads : {1, 4}) {
      set_thread_count(threads);
      std::vector<uint32_t> out(n, UINT32_MAX);
      const std::vector<size_t> first = stable_scatter(
          n, keys, chunks, [&](size_t i) { return key[i]; }, [&](size_t i, size_t to) { out[to] = uint32_t(i); });
      EXPECT_EQ(out, ref) << chunks << " chunks, " << threads << " threads";
      ASSERT_EQ(first.size(), keys + 1);
      EXPECT_EQ(first[keys], n);
      for (size_t k = 0; k < keys; ++k)
        EXPECT_EQ(first[k + 1] - first[k], size_t(std::count(key.begin(), key.end(), uint32_t(k))));
    }
  set_thread_count(0);
}
}  // namespace
}  // namespace nkd
