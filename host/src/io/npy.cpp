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

std::vector<float> load_npy_float32(const std::string& path, size_t cols_expected) {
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
    throw InputError(path, "shape must be (N, " + std::to_string(cols_expected) + ")");
  uint64_t rows = std::stoull(m[1]), cols = std::stoull(m[2]);
  const std::string want = "(N, " + std::to_string(cols_expected) + ")";
  if (cols != cols_expected)
    throw InputError(path, "shape (" + std::to_string(rows) + ", " + std::to_string(cols) + ") is not " + want);
  if (rows == 0) throw InputError(path, "no rows (shape (0, " + std::to_string(cols) + "))");
  uint64_t bytes = rows * cols * 4;
  if (size - data_at != bytes)
    throw InputError(path, "size mismatch: shape says " + std::to_string(bytes) + " data bytes, file has " +
                               std::to_string(size - data_at));
  std::vector<float> v(rows * cols);
  f.seekg(std::streamoff(data_at));
  f.read(reinterpret_cast<char*>(v.data()), std::streamsize(bytes));
  if (!f) throw InputError(path, "read failed");
  size_t bad = 0, first = 0;
  for (size_t r = 0; r < rows; ++r)
    for (size_t c = 0; c < cols; ++c)
      if (!std::isfinite(v[r * cols + c])) {
        if (bad++ == 0) first = r;
        break;
      }
  if (bad) throw InputError(path, std::to_string(bad) + " rows with NaN/Inf values (first at row " + std::to_string(first) + ")");
  return v;
}

std::vector<Vec3> load_npy_points(const std::string& path) {
  std::vector<float> v = load_npy_float32(path, 3);
  std::vector<Vec3> pts(v.size() / 3);
  for (size_t i = 0; i < pts.size(); ++i) pts[i] = Vec3(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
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
