// SPDX-License-Identifier: MIT
// A point as the fast builder moves it: its coordinates and its index in one 16-byte record, so a
// partition moves a point with one load and one store. populate_points can write a populated
// top's points as records in leaf order, which the fast expansion then builds on directly.
#pragma once
#include <cstdint>

#include "nkd/core/buffer.h"

namespace nkd {

struct alignas(16) PointRecord {
  float c[3];
  uint32_t id;
};
static_assert(sizeof(PointRecord) == 16, "a point record is one 16-byte vector");

/// Records in a tree's leaf order: record i is point prim_indices[i].
using PointRecords = RawBuffer<PointRecord>;

}  // namespace nkd
