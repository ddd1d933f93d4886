// SPDX-License-Identifier: MIT
// .nkdt round trip and bad tree files.
#include <gtest/gtest.h>

#include <cmath>

#include <cstring>
#include <fstream>
#include <iterator>

#include "nkd/core/error.h"
#include "nkd/io/tree_file.h"
#include "nkd/kdtree/build_greedy.h"
#include "test_support.h"

using namespace nkd;

TEST(TreeFile, RoundTripsBitForBit) {
  auto pts = test::clustered_points(3000, 1);
  KdTree t = build_greedy_points(pts, CostParams(), GreedyOptions());
  std::string p = test::temp_dir() + "/t.nkdt";
  save_tree(t, p);
  KdTree u = load_tree(p);
  ASSERT_EQ(u.nodes.size(), t.nodes.size());
  EXPECT_EQ(0, std::memcmp(u.nodes.data(), t.nodes.data(), t.nodes.size() * sizeof(KdNode)));
  EXPECT_EQ(u.prim_indices, t.prim_indices);
  EXPECT_EQ(u.bounds, t.bounds);
}

TEST(TreeFile, JsonDumpHasEveryNode) {
  auto pts = test::random_points(50, 2);
  KdTree t = build_greedy_points(pts, CostParams(), GreedyOptions());
  std::string j = tree_to_json(t);
  EXPECT_NE(j.find("\"nodes\""), std::string::npos);
  EXPECT_NE(j.find("nkd-tree-json"), std::string::npos);
}

TEST(TreeFile, RecordsWhatItWasBuiltOverAndRefusesOtherPoints) {
  std::string d = test::temp_dir();
  auto pts = test::random_points(500, 8);
  KdTree t = build_greedy_points(pts, CostParams(), GreedyOptions());
  save_tree(t, d + "/fp.nkdt", fingerprint_points(pts));
  PrimFingerprint fp;
  load_tree(d + "/fp.nkdt", &fp);
  EXPECT_TRUE(fp == fingerprint_points(pts));
  check_tree_fingerprint(d + "/fp.nkdt", fp, fingerprint_points(pts), "pts");
  // The same points permuted, one point moved by an ulp, one point fewer: all refused.
  auto perm = pts;
  std::swap(perm[0], perm[1]);
  auto moved = pts;
  moved[7].x = std::nextafter(moved[7].x, 2.0f);
  auto fewer = pts;
  fewer.pop_back();
  for (const auto* other : {&perm, &moved, &fewer})
    EXPECT_THROW(check_tree_fingerprint(d + "/fp.nkdt", fp, fingerprint_points(*other), "other"), InputError);
  // A file without a fingerprint cannot be checked: refused unless the caller trusts it.
  save_tree(t, d + "/nofp.nkdt");
  load_tree(d + "/nofp.nkdt", &fp);
  EXPECT_FALSE(fp.recorded());
  EXPECT_THROW(check_tree_fingerprint(d + "/nofp.nkdt", fp, fingerprint_points(pts), "pts"), InputError);
}

TEST(TreeFile, BadFilesGiveClearErrors) {
  std::string d = test::temp_dir();
  auto pts = test::random_points(200, 3);
  KdTree t = build_greedy_points(pts, CostParams(), GreedyOptions());
  std::string good = d + "/good.nkdt";
  save_tree(t, good);
  std::ifstream f(good, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(f)), {});
  auto expect = [&](const std::string& name, const std::string& content, const std::string& frag) {
    std::string p = d + "/" + name;
    test::write_text(p, content);
    try {
      load_tree(p);
      ADD_FAILURE() << name << ": expected an error";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(frag), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  };
  expect("trunc.nkdt", bytes.substr(0, bytes.size() - 8), "size mismatch");
  expect("short.nkdt", bytes.substr(0, 10), "truncated header");
  std::string magic = bytes;
  magic[0] = 'X';
  expect("magic.nkdt", magic, "bad magic");
  std::string ver = bytes;
  ver[4] = 9;
  expect("version.nkdt", ver, "version 9 not supported");
  // Corrupt the right-child index of the root (bytes 96 + 8..11: after the header and the
  // fingerprint) to point at itself.
  std::string bad = bytes;
  uint32_t zero = 0;
  std::memcpy(&bad[96 + 8], &zero, 4);
  expect("structure.nkdt", bad, "invalid tree");
  // A duplicated index (two leaves share a point, another is in none) and one out of range.
  const size_t idx_at = 96 + 16 * t.nodes.size();
  std::string dup = bytes;
  std::memcpy(&dup[idx_at], &dup[idx_at + 4], 4);
  expect("duplicate.nkdt", dup, "referenced twice");
  std::string range = bytes;
  uint32_t big = 5000;
  std::memcpy(&range[idx_at], &big, 4);
  expect("range.nkdt", range, "references point 5000");
  EXPECT_THROW(load_tree(d + "/nope.nkdt"), InputError);
}
