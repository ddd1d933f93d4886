// SPDX-License-Identifier: MIT
#include <gtest/gtest.h>

#include <cstdint>

#include "nkd/core/buffer.h"

namespace nkd {
namespace {
TEST(RawBuffer, HoldsWhatIsWrittenMovesAndAligns) {
  for (size_t n : {size_t(0), size_t(1), size_t(1000), size_t(3) << 20}) {
    RawBuffer<uint32_t> b(n);
    EXPECT_EQ(b.size(), n);
    if (n == 0) {
      EXPECT_EQ(b.data(), nullptr);
      continue;
    }
    EXPECT_EQ(reinterpret_cast<uintptr_t>(b.data()) % 64, 0u);
    if (n * sizeof(uint32_t) >= (size_t(1) << 21)) {
      EXPECT_EQ(reinterpret_cast<uintptr_t>(b.data()) % (1u << 21), 0u);
    }
    for (size_t i = 0; i < n; ++i) b[i] = uint32_t(i * 7);
    RawBuffer<uint32_t> moved(std::move(b));
    EXPECT_EQ(b.size(), 0u);
    EXPECT_EQ(b.data(), nullptr);
    ASSERT_EQ(moved.size(), n);
    bool same = true;
    for (size_t i = 0; i < n; ++i) same = same && moved[i] == uint32_t(i * 7);
    EXPECT_TRUE(same);
    RawBuffer<uint32_t> assigned(5);
    assigned = std::move(moved);
    EXPECT_EQ(assigned.size(), n);
    EXPECT_EQ(assigned[n - 1], uint32_t((n - 1) * 7));
  }
}
}  // namespace
}  // namespace nkd
