// SPDX-License-Identifier: MIT
// .npy points in and results out: round trip, and clear errors naming the file for bad input.
#include <gtest/gtest.h>

#include <filesystem>

#include <cmath>
#include <fstream>

#include "nkd/core/error.h"
#include "nkd/io/npy.h"
#include "test_support.h"

using namespace nkd;

namespace {
void expect_error(const std::string& path, const std::string& what) {
  try {
    load_npy_points(path);
    ADD_FAILURE() << "no error for " << path;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}
std::string raw_npy(const std::string& header_dict, size_t data_bytes) {
  std::string h = header_dict;
  while ((10 + h.size() + 1) % 64) h.push_back(' ');
  h.push_back('\n');
  std::string out = std::string("\x93NUMPY\x01\x00", 8);
  uint16_t len = uint16_t(h.size());
  out.append(reinterpret_cast<const char*>(&len), 2);
  out += h;
  out.append(data_bytes, '\0');
  return out;
}
}  // namespace

TEST(Npy, PointsRoundTrip) {
  std::string d = test::temp_dir();
  auto pts = test::random_points(1000, 3);
  save_npy_points(d + "/p.npy", pts);
  EXPECT_EQ(load_npy_points(d + "/p.npy"), pts);
  // The header is what NumPy writes: 64-byte aligned data, version 1.0.
  std::ifstream f(d + "/p.npy", std::ios::binary | std::ios::ate);
  EXPECT_EQ(size_t(f.tellg()), 128u + 1000 * 12);
}

TEST(Npy, BadFilesGiveClearErrors) {
  std::string d = test::temp_dir();
  expect_error(d + "/missing.npy", "cannot open");
  test::write_text(d + "/magic.npy", "not numpy at all");
  expect_error(d + "/magic.npy", "bad magic");
  test::write_text(d + "/i4.npy", raw_npy("{'descr': '<i4', 'fortran_order': False, 'shape': (2, 3), }", 24));
  expect_error(d + "/i4.npy", "dtype <i4");
  test::write_text(d + "/shape.npy", raw_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 4), }", 32));
  expect_error(d + "/shape.npy", "is not (N, 3)");
  test::write_text(d + "/short.npy", raw_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (5, 3), }", 24));
  expect_error(d + "/short.npy", "size mismatch");
  // A shape claiming far more rows than the file holds, and dimensions too long to be sizes.
  test::write_text(d + "/wrap.npy",
                   raw_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (999999999999999, 3), }", 24));
  expect_error(d + "/wrap.npy", "size mismatch");
  test::write_text(
      d + "/digits.npy",
      raw_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (123456789012345678901234567890, 3), }", 24));
  expect_error(d + "/digits.npy", "not a plausible size");
  std::filesystem::create_directories(d + "/dir.npy");
  expect_error(d + "/dir.npy", "is a folder");
  test::write_text(d + "/empty.npy", raw_npy("{'descr': '<f4', 'fortran_order': False, 'shape': (0, 3), }", 0));
  expect_error(d + "/empty.npy", "no rows");
  auto pts = test::random_points(10, 4);
  pts[3].y = NAN;
  pts[7].z = INFINITY;
  save_npy_points(d + "/nan.npy", pts);
  expect_error(d + "/nan.npy", "2 rows with NaN/Inf values (first at row 3)");
}

TEST(Npy, Float64AndFortranOrderAreConvertedAndSaidSo) {
  std::string d = test::temp_dir();
  // (2, 3): rows (1, 2, 3) and (4, 5, 6).
  std::vector<double> c_order = {1, 2, 3, 4, 5, 6}, f_order = {1, 4, 2, 5, 3, 6};
  std::string note;
  test::write_text(d + "/f8.npy", raw_npy("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }", 0) +
                                      std::string(reinterpret_cast<const char*>(c_order.data()), 48));
  EXPECT_EQ(load_npy_float32(d + "/f8.npy", 3, &note), (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_NE(note.find("float64 converted to float32"), std::string::npos) << note;
  test::write_text(d + "/f8f.npy", raw_npy("{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }", 0) +
                                       std::string(reinterpret_cast<const char*>(f_order.data()), 48));
  EXPECT_EQ(load_npy_float32(d + "/f8f.npy", 3, &note), (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_NE(note.find("Fortran order converted"), std::string::npos) << note;
  std::vector<double> big = {1, 2, 3, 1e300, 5, 6};
  test::write_text(d + "/f8big.npy", raw_npy("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }", 0) +
                                         std::string(reinterpret_cast<const char*>(big.data()), 48));
  expect_error(d + "/f8big.npy", "beyond float32's range");
  save_npy_points(d + "/plain.npy", {Vec3(1, 2, 3)});
  load_npy_points(d + "/plain.npy", &note);
  EXPECT_EQ(note, "");
}

TEST(Npy, RayFilesHaveSixColumns) {
  std::string d = test::temp_dir();
  std::vector<float> rays = {0, 0, 0, 0, 0, 1, 1, 2, 3, 1, 0, 0};
  save_npy_float32(d + "/rays.npy", rays, 2, 6);
  EXPECT_EQ(load_npy_float32(d + "/rays.npy", 6), rays);
  try {
    load_npy_float32(d + "/rays.npy", 3);
    FAIL() << "a (2, 6) file read as (N, 3)";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("is not (N, 3)"), std::string::npos) << e.what();
  }
  rays[4] = NAN;
  save_npy_float32(d + "/nan_rays.npy", rays, 2, 6);
  EXPECT_THROW(load_npy_float32(d + "/nan_rays.npy", 6), InputError);
}
