// SPDX-License-Identifier: MIT
// NumPy .npy files (format versions 1.0-3.0, little-endian): float32 or float64, C or Fortran order,
// N x 3 point and query files in (float64 and Fortran order converted, the conversion stated);
// int64 / float32 N x k result arrays out. Anything else is an InputError naming the file and the
// problem (dtype, shape, truncation, lying sizes, NaN/Inf coordinates).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "nkd/core/vec.h"

namespace nkd {

/// Reads a float32 or float64 (N, cols) array into row-major float32. NaN/Inf entries are rejected
/// with their row count. `conversion`, when given, says what was converted ("" for none).
std::vector<float> load_npy_float32(const std::string& path, size_t cols, std::string* conversion = nullptr);
/// Reads an (N, 3) array of points, checked as validate_points does (geometry/mesh.h).
std::vector<Vec3> load_npy_points(const std::string& path, std::string* conversion = nullptr);

void save_npy_points(const std::string& path, const std::vector<Vec3>& points);
/// Row-major rows x cols arrays.
void save_npy_int64(const std::string& path, const std::vector<int64_t>& v, size_t rows, size_t cols);
void save_npy_float32(const std::string& path, const std::vector<float>& v, size_t rows, size_t cols);

}  // namespace nkd
