// SPDX-License-Identifier: MIT
// NumPy .npy files (format versions 1.0-3.0, little-endian, C order): float32 N x 3 point and
// query files in; int64 / float32 N x k result arrays out. Anything else is an InputError naming
// the file and the problem (dtype, shape, fortran order, truncation, NaN/Inf coordinates).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "nkd/core/vec.h"

namespace nkd {

/// Reads a float32 (N, cols) array, row-major. NaN/Inf entries are rejected with their row count.
std::vector<float> load_npy_float32(const std::string& path, size_t cols);
/// Reads a float32 (N, 3) array of points.
std::vector<Vec3> load_npy_points(const std::string& path);

void save_npy_points(const std::string& path, const std::vector<Vec3>& points);
/// Row-major rows x cols arrays.
void save_npy_int64(const std::string& path, const std::vector<int64_t>& v, size_t rows, size_t cols);
void save_npy_float32(const std::string& path, const std::vector<float>& v, size_t rows, size_t cols);

}  // namespace nkd
