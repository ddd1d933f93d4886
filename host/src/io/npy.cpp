// SPDX-License-Identifier: MIT
#include "nkd/io/npy.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "nkd/core/error.h"
#include "nkd/geometry/mesh.h"
#include "nkd/io/file.h"

namespace nkd {
namespace {

void write_npy(const std::string& path, const char* descr, const void* data, size_t bytes, size_t rows, size_t cols) {
  std::string header = "{'descr': '" + std::string(descr) + "', 'fortran_order': False, 'shape': (" +
                       std::to_string(rows) + ", " + std::to_string(cols) + "), }";
  // Magic (6) + version (2) + length (2) + header, padded with spaces to a multiple of 64, '\n'.
  size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header.push_back('\n');
  uint16_t len = uint16_t(header.size());
  std::string out("\x93NUMPY\x01\x00", 8);
  out.append(reinterpret_cast<const char*>(&len), 2);
  out += header;
  out.append(static_cast<const char*>(data), bytes);
  write_file_atomic(path, out);
}

// The header of an open .npy file (magic, version, length checked against the file's size);
// data_at: where the data starts.
std::string read_header(const std::string& path, std::ifstream& f, uint64_t size, uint64_t& data_at) {
  char magic[8];
  if (size < 10 || !f.read(magic, 8) || std::memcmp(magic, "\x93NUMPY", 6) != 0)
    throw InputError(path, "not a .npy file (bad magic)");
  const int major = static_cast<unsigned char>(magic[6]);
  uint32_t hlen = 0;
  if (major == 1) {
    uint16_t h16 = 0;
    f.read(reinterpret_cast<char*>(&h16), 2);
    hlen = h16;
  } else if (major == 2 || major == 3) {
    f.read(reinterpret_cast<char*>(&hlen), 4);
  } else {
    throw InputError(path, ".npy format version " + std::to_string(major) + " not supported");
  }
  // The header length is checked against the file before anything is allocated from it.
  data_at = uint64_t(f.tellg()) + hlen;
  if (!f || data_at > size)
    throw InputError(path, "truncated .npy header (" + std::to_string(hlen) + " bytes claimed)");
  if (hlen > 65536) throw InputError(path, ".npy header of " + std::to_string(hlen) + " bytes (more than 64 KiB)");
  std::string header(hlen, '\0');
  f.read(header.data(), hlen);
  return header;
}

struct NpyHeader {
  std::string descr;
  bool f64 = false, fortran = false;
  uint64_t rows = 0, cols = 0;
};

// The header dict, scanned by hand (no regex: it is untrusted and read per file): the value
// after each key, spaces skipped. The shape must be (N, cols_expected).
NpyHeader parse_header(const std::string& path, const std::string& header, size_t cols_expected) {
  auto skip = [&](size_t at) {
    while (at < header.size() && (header[at] == ' ' || header[at] == '\t')) ++at;
    return at;
  };
  auto value_of = [&](const std::string& key) -> size_t {
    size_t at = header.find(key);
    if (at == std::string::npos) return at;
    at = skip(at + key.size());
    return at < header.size() && header[at] == ':' ? skip(at + 1) : std::string::npos;
  };
  auto digits_at = [&](size_t& at) {
    const size_t from = at;
    while (at < header.size() && header[at] >= '0' && header[at] <= '9') ++at;
    return header.substr(from, at - from);
  };
  NpyHeader h;
  size_t at = value_of("'descr'");
  const size_t close = at == std::string::npos || header[at] != '\'' ? std::string::npos : header.find('\'', at + 1);
  if (close == std::string::npos) throw InputError(path, "no dtype in .npy header");
  h.descr = header.substr(at + 1, close - at - 1);
  h.f64 = h.descr == "<f8" || h.descr == "=f8";
  if (h.descr != "<f4" && h.descr != "=f4" && !h.f64)
    throw InputError(path, "dtype " + h.descr + " not supported (expected float32 '<f4' or float64 '<f8')");
  at = value_of("'fortran_order'");
  h.fortran = at != std::string::npos && header.compare(at, 4, "True") == 0;
  std::string d1, d2;
  at = value_of("'shape'");
  bool shape_ok = at != std::string::npos && header[at] == '(';
  if (shape_ok) {
    at = skip(at + 1);
    d1 = digits_at(at);
    at = skip(at);
    shape_ok = !d1.empty() && at < header.size() && header[at] == ',';
  }
  if (shape_ok) {
    at = skip(at + 1);
    d2 = digits_at(at);
    at = skip(at);
    if (at < header.size() && header[at] == ',') at = skip(at + 1);
    shape_ok = !d2.empty() && at < header.size() && header[at] == ')';
  }
  if (!shape_ok) throw InputError(path, "shape must be (N, " + std::to_string(cols_expected) + ")");
  // Dimensions parsed only when short enough (std::stoull throws its own text on 30 digits).
  auto dim = [&](const std::string& digits) {
    if (digits.size() > 15) throw InputError(path, "shape dimension " + digits + " is not a plausible size");
    return uint64_t(std::stoull(digits));
  };
  h.rows = dim(d1);
  h.cols = dim(d2);
  const std::string want = "(N, " + std::to_string(cols_expected) + ")";
  if (h.cols != cols_expected)
    throw InputError(path, "shape (" + std::to_string(h.rows) + ", " + std::to_string(h.cols) + ") is not " + want);
  if (h.rows == 0) throw InputError(path, "no rows (shape (0, " + std::to_string(h.cols) + "))");
  return h;
}

// The data as float32, row-major (float64 rounded, Fortran order transposed; `conversion` says so).
std::vector<float> read_data(const std::string& path, std::ifstream& f, const NpyHeader& h, std::string* conversion) {
  const size_t n = size_t(h.rows * h.cols);
  std::vector<float> v(n);
  if (h.f64) {
    std::vector<double> d(n);
    f.read(reinterpret_cast<char*>(d.data()), std::streamsize(n * 8));
    if (!f) throw InputError(path, "read failed");
    size_t beyond = 0;
    for (size_t i = 0; i < n; ++i) {
      v[i] = float(d[i]);
      beyond += std::isfinite(d[i]) && !std::isfinite(v[i]);
    }
    if (beyond)
      throw InputError(path, std::to_string(beyond) + " float64 values beyond float32's range (|x| > 3.4e38)");
    if (conversion) *conversion = "float64 converted to float32 (rounded to nearest)";
  } else {
    f.read(reinterpret_cast<char*>(v.data()), std::streamsize(n * 4));
    if (!f) throw InputError(path, "read failed");
  }
  if (h.fortran) {
    // Column-major on disk: transpose into the row-major layout the callers use.
    std::vector<float> t(n);
    for (size_t r = 0; r < h.rows; ++r)
      for (size_t c = 0; c < h.cols; ++c) t[r * h.cols + c] = v[c * h.rows + r];
    v.swap(t);
    if (conversion) *conversion += std::string(conversion->empty() ? "" : "; ") + "Fortran order converted to C order";
  }
  return v;
}

}  // namespace

std::vector<float> load_npy_float32(const std::string& path, size_t cols_expected, std::string* conversion) {
  if (conversion) conversion->clear();
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(path, "is a folder, not a .npy file");
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw InputError(path, "cannot open file");
  const uint64_t size = uint64_t(f.tellg());
  f.seekg(0);
  uint64_t data_at = 0;
  const NpyHeader h = parse_header(path, read_header(path, f, size, data_at), cols_expected);
  const uint64_t rows = h.rows, cols = h.cols, item = h.f64 ? 8 : 4;
  // Compared by division, so no product of the claimed dimensions can wrap.
  if ((size - data_at) / (cols * item) != rows || (size - data_at) % (cols * item) != 0)
    throw InputError(path, "size mismatch: shape (" + std::to_string(rows) + ", " + std::to_string(cols) + ") of " +
                               h.descr + " needs " + std::to_string(rows) + " x " + std::to_string(cols * item) +
                               " data bytes, the file has " + std::to_string(size - data_at));
  f.seekg(std::streamoff(data_at));
  std::vector<float> v = read_data(path, f, h, conversion);
  size_t bad = 0, first = 0;
  for (size_t r = 0; r < rows; ++r)
    for (size_t c = 0; c < cols; ++c)
      if (!std::isfinite(v[r * cols + c])) {
        if (bad++ == 0) first = r;
        break;
      }
  if (bad)
    throw InputError(path,
                     std::to_string(bad) + " rows with NaN/Inf values (first at row " + std::to_string(first) + ")");
  return v;
}

std::vector<Vec3> load_npy_points(const std::string& path, std::string* conversion) {
  std::vector<float> v = load_npy_float32(path, 3, conversion);
  std::vector<Vec3> pts(v.size() / 3);
  for (size_t i = 0; i < pts.size(); ++i) pts[i] = Vec3(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
  validate_points(pts, path);  // coordinates within the range every query and build works in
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
