// SPDX-License-Identifier: MIT
#include "nkd/io/npy.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <regex>

#include "nkd/core/error.h"

namespace nkd {
namespace {

void write_npy(const std::string& path, const char* descr, const void* data, size_t bytes, size_t rows, size_t cols) {
  std::ofstream f(path, std::ios::binary);
  if (!f) throw InputError(path, "cannot open for writing");
  std::string header = "{'descr': '" + std::string(descr) + "', 'fortran_order': False, 'shape': (" +
                       std::to_string(rows) + ", " + std::to_string(cols) + "), }";
  // Magic (6) + version (2) + length (2) + header, padded with spaces to a multiple of 64, '\n'.
  size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header.push_back('\n');
  uint16_t len = uint16_t(header.size());
  f.write("\x93NUMPY\x01\x00", 8);
  f.write(reinterpret_cast<const char*>(&len), 2);
  f.write(header.data(), std::streamsize(header.size()));
  f.write(static_cast<const char*>(data), std::streamsize(bytes));
  if (!f) throw InputError(path, "write failed");
}

}  // namespace

std::vector<Vec3> load_npy_points(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw InputError(path, "cannot open file");
  uint64_t size = uint64_t(f.tellg());
  f.seekg(0);
  char magic[8];
  if (size < 10 || !f.read(magic, 8) || std::memcmp(magic, "\x93NUMPY", 6) != 0)
    throw InputError(path, "not a .npy file (bad magic)");
  int major = static_cast<unsigned char>(magic[6]);
  uint32_t hlen = 0;
  if (major == 1) {
    uint16_t h16;
    f.read(reinterpret_cast<char*>(&h16), 2);
    hlen = h16;
  } else if (major == 2 || major == 3) {
    f.read(reinterpret_cast<char*>(&hlen), 4);
  } else {
    throw InputError(path, ".npy format version " + std::to_string(major) + " not supported");
  }
  uint64_t data_at = uint64_t(f.tellg()) + hlen;
  if (!f || data_at > size) throw InputError(path, "truncated .npy header");
  std::string header(hlen, '\0');
  f.read(header.data(), hlen);
  std::smatch m;
  if (!std::regex_search(header, m, std::regex("'descr'\\s*:\\s*'([^']*)'")))
    throw InputError(path, "no dtype in .npy header");
  std::string descr = m[1];
  if (descr != "<f4" && descr != "=f4")
    throw InputError(path, "dtype " + descr + " not supported (expected float32, '<f4')");
  if (std::regex_search(header, std::regex("'fortran_order'\\s*:\\s*True")))
    throw InputError(path, "fortran-ordered arrays not supported (save with np.ascontiguousarray)");
  if (!std::regex_search(header, m, std::regex("'shape'\\s*:\\s*\\(\\s*(\\d+)\\s*,\\s*(\\d+)\\s*,?\\s*\\)")))
    throw InputError(path, "shape must be (N, 3)");
  uint64_t rows = std::stoull(m[1]), cols = std::stoull(m[2]);
  if (cols != 3) throw InputError(path, "shape (" + std::to_string(rows) + ", " + std::to_string(cols) + ") is not (N, 3)");
  if (rows == 0) throw InputError(path, "no points (shape (0, 3))");
  if (size - data_at != rows * 12)
    throw InputError(path, "size mismatch: shape says " + std::to_string(rows * 12) + " data bytes, file has " +
                               std::to_string(size - data_at));
  std::vector<Vec3> pts(rows);
  f.seekg(std::streamoff(data_at));
  f.read(reinterpret_cast<char*>(pts.data()), std::streamsize(rows * 12));
  if (!f) throw InputError(path, "read failed");
  size_t bad = 0, first = 0;
  for (size_t i = 0; i < pts.size(); ++i)
    if (!std::isfinite(pts[i].x) || !std::isfinite(pts[i].y) || !std::isfinite(pts[i].z))
      if (bad++ == 0) first = i;
  if (bad)
    throw InputError(path, std::to_string(bad) + " rows with NaN/Inf coordinates (first at row " + std::to_string(first) + ")");
  return pts;
}

void save_npy_points(const std::string& path, const std::vector<Vec3>& points) {
  write_npy(path, "<f4", points.data(), points.size() * 12, points.size(), 3);
}

void save_npy_int64(const std::string& path, const std::vector<int64_t>& v, size_t rows, size_t cols) {
  write_npy(path, "<i8", v.data(), v.size() * 8, rows, cols);
}

void save_npy_float32(const std::string& path, const std::vector<float>& v, size_t rows, size_t cols) {
  write_npy(path, "<f4", v.data(), v.size() * 4, rows, cols);
}

}  // namespace nkd
