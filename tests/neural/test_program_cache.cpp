// SPDX-License-Identifier: MIT
// The on-disk program cache (cl/context.h): a second context builds from the device binary the
// first one wrote, and its kernels give the same trees bit for bit; a damaged binary is rebuilt
// from source and rewritten; "off" writes nothing.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "nkd/cl/context.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/neural/model.h"
#include "test_support.h"

using namespace nkd;
namespace fs = std::filesystem;

namespace {

// Points NKD_CL_CACHE_DIR at a fresh folder for one test and restores it after.
class ProgramCache : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::opencl_device()) GTEST_SKIP() << "no OpenCL device";
    if (const char* old = std::getenv("NKD_CL_CACHE_DIR")) old_ = old, had_ = true;
    dir_ = fs::path(::testing::TempDir()) /
           ("nkd_cl_cache_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    setenv("NKD_CL_CACHE_DIR", dir_.c_str(), 1);
  }
  void TearDown() override {
    if (had_)
      setenv("NKD_CL_CACHE_DIR", old_.c_str(), 1);
    else
      unsetenv("NKD_CL_CACHE_DIR");
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  size_t files() const {
    if (!fs::exists(dir_)) return 0;
    size_t n = 0;
    for (const auto& e : fs::directory_iterator(dir_)) n += e.path().extension() == ".clbin";
    return n;
  }
  fs::path dir_;
  std::string old_;
  bool had_ = false;
};

NeuralConfig small_config() {
  NeuralConfig c;
  c.depth = 3;
  c.encoder.hist_bins = 16;
  c.encoder.hidden = {16};
  return c;
}

KdTree infer(cl::Context& ctx, const std::vector<Vec3>& pts) {
  NeuralConfig c = small_config();
  NeuralCl net(ctx, c, false, NeuralCl::Programs::kInference);
  net.set_params(init_params(c, 5));
  return infer_top_tree(net, pts, bounds_of(pts), Inference::kRecursive, c.depth);
}

}  // namespace

TEST_F(ProgramCache, SecondContextBuildsFromTheBinaryAndGivesTheSameTree) {
  auto pts = test::clustered_points(2048, 3);
  cl::Context first;
  KdTree a = infer(first, pts);
  EXPECT_EQ(first.cache_hits(), 0);
  EXPECT_EQ(first.cache_misses(), 2) << "inference builds encoder_forward.cl and tree_forward.cl only";
  EXPECT_EQ(files(), 2u);
  cl::Context second;
  KdTree b = infer(second, pts);
  EXPECT_EQ(second.cache_hits(), 2);
  EXPECT_EQ(second.cache_misses(), 0);
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (size_t i = 0; i < a.nodes.size(); ++i) {
    EXPECT_EQ(a.nodes[i].axis, b.nodes[i].axis) << i;
    EXPECT_EQ(a.nodes[i].split, b.nodes[i].split) << i;
  }
}

TEST_F(ProgramCache, DamagedBinaryIsRebuiltFromSourceAndRewritten) {
  {
    cl::Context c;
    c.program("adam.cl");
  }
  ASSERT_EQ(files(), 1u);
  fs::path bin = fs::directory_iterator(dir_)->path();
  const auto size = fs::file_size(bin);
  for (uintmax_t keep : {uintmax_t(0), uintmax_t(12), size / 2}) {
    fs::resize_file(bin, keep);
    cl::Context c;
    c.program("adam.cl");
    EXPECT_EQ(c.cache_hits(), 0) << "kept " << keep << " bytes";
    EXPECT_EQ(c.cache_misses(), 1);
    EXPECT_EQ(fs::file_size(bin), size) << "rewritten whole";
  }
  // Bytes changed inside the binary: the checksum refuses it before the driver sees it.
  {
    std::fstream f(bin, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(std::streamoff(size / 2));
    f.write("garbage!", 8);
  }
  cl::Context c;
  c.program("adam.cl");
  EXPECT_EQ(c.cache_hits(), 0);
  EXPECT_EQ(c.cache_misses(), 1);
  cl::Context d;
  d.program("adam.cl");
  EXPECT_EQ(d.cache_hits(), 1) << "the rewritten binary serves the next context";
}

TEST_F(ProgramCache, OffWritesNothing) {
  setenv("NKD_CL_CACHE_DIR", "off", 1);
  cl::Context c;
  c.program("adam.cl");
  EXPECT_EQ(c.cache_hits(), 0);
  EXPECT_EQ(c.cache_misses(), 1);
  EXPECT_EQ(files(), 0u);
  EXPECT_EQ(cl::program_cache_dir(), "");
}
