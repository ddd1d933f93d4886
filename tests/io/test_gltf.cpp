// SPDX-License-Identifier: MIT
// The glTF loader on every shared scene and on broken files the tests write themselves.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "nkd/core/error.h"
#include "nkd/io/gltf.h"
#include "nkd/io/scenes.h"
#include "test_support.h"

using namespace nkd;

namespace {

struct Buf {
  std::vector<uint8_t> bytes;
  size_t add(const void* p, size_t n) {
    while (bytes.size() % 4) bytes.push_back(0);
    size_t off = bytes.size();
    bytes.insert(bytes.end(), static_cast<const uint8_t*>(p), static_cast<const uint8_t*>(p) + n);
    return off;
  }
};

// A unit quad (2 triangles) with the given index type (5121 u8, 5123 u16, 5125 u32, 0 none),
// mode and node JSON; returns the path of the written GLB.
std::string quad(const std::string& name, int index_type = 5125, int mode = 4, const std::string& nodes = "",
                 const std::string& extra = "", int stride = 0, float bad = 0) {
  Buf b;
  std::vector<float> pos = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  if (bad != 0) pos[4] = bad;
  std::vector<float> strided;
  if (stride) {
    for (size_t v = 0; v < 4; ++v) {
      for (int k = 0; k < 3; ++k) strided.push_back(pos[v * 3 + size_t(k)]);
      for (int k = 3; k < stride / 4; ++k) strided.push_back(-99.0f);  // padding that must be skipped
    }
  }
  const std::vector<float>& pdata = stride ? strided : pos;
  size_t poff = b.add(pdata.data(), pdata.size() * 4);
  std::vector<uint32_t> tri = mode == 4 ? std::vector<uint32_t>{0, 1, 2, 0, 2, 3} : std::vector<uint32_t>{0, 1, 3, 2};
  if (mode == 6) tri = {0, 1, 2, 3};
  size_t ioff = 0, ilen = 0;
  if (index_type == 5121) {
    std::vector<uint8_t> i(tri.begin(), tri.end());
    ioff = b.add(i.data(), i.size()), ilen = i.size();
  } else if (index_type == 5123) {
    std::vector<uint16_t> i(tri.begin(), tri.end());
    ioff = b.add(i.data(), i.size() * 2), ilen = i.size() * 2;
  } else if (index_type == 5125) {
    ioff = b.add(tri.data(), tri.size() * 4), ilen = tri.size() * 4;
  }
  std::ostringstream j;
  j << R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)";
  j << (nodes.empty() ? R"("nodes":[{"mesh":0}],)" : nodes + ",");
  j << R"("meshes":[{"primitives":[{"attributes":{"POSITION":0})";
  if (index_type) j << R"(,"indices":1)";
  j << R"(,"mode":)" << mode << "}]}],";
  j << R"("buffers":[{"byteLength":)" << ((b.bytes.size() + 3) / 4 * 4) << "}],";
  j << R"("bufferViews":[{"buffer":0,"byteOffset":)" << poff << R"(,"byteLength":)" << pdata.size() * 4;
  if (stride) j << R"(,"byteStride":)" << stride;
  j << "}";
  if (index_type) j << R"(,{"buffer":0,"byteOffset":)" << ioff << R"(,"byteLength":)" << ilen << "}";
  j << R"(],"accessors":[{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3"})";
  if (index_type)
    j << R"(,{"bufferView":1,"componentType":)" << index_type << R"(,"count":)" << tri.size() << R"(,"type":"SCALAR"})";
  j << "]" << extra << "}";
  std::string path = test::temp_dir() + "/" + name + ".glb";
  test::write_glb(path, j.str(), b.bytes);
  return path;
}

std::string error_of(const std::string& path) {
  try {
    load_gltf(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

void expect_error(const std::string& path, const std::string& fragment) {
  std::string e = error_of(path);
  EXPECT_NE(e.find(path), std::string::npos) << "error must name the file: " << e;
  EXPECT_NE(e.find(fragment), std::string::npos) << "expected '" << fragment << "' in: " << e;
}

}  // namespace

TEST(Gltf, LoadsEveryIndexTypeAndMode) {
  for (int it : {0, 5121, 5123, 5125}) {
    Scene s = load_gltf(quad("q" + std::to_string(it), it, it == 0 ? 4 : 4));
    EXPECT_EQ(s.mesh.triangle_count(), it == 0 ? 1u : 2u) << "index type " << it;  // 4 vertices unindexed: 1 tri
  }
  EXPECT_EQ(load_gltf(quad("strip", 5125, 5)).mesh.triangle_count(), 2u);
  EXPECT_EQ(load_gltf(quad("fan", 5125, 6)).mesh.triangle_count(), 2u);
  // A file of lines alone has no usable triangles: an error that says so.
  std::string lines = quad("lines", 5125, 1);
  EXPECT_NE(error_of(lines).find("no usable triangles"), std::string::npos) << error_of(lines);
}

TEST(Gltf, HonoursByteStride) {
  Scene s = load_gltf(quad("stride", 5125, 4, "", "", 20));
  Bounds b = s.mesh.bounds();
  EXPECT_EQ(b.lo, Vec3(0, 0, 0));
  EXPECT_EQ(b.hi, Vec3(1, 1, 0));
}

TEST(Gltf, AppliesNestedTransforms) {
  // Parent translates by (10, 0, 0) and scales by 2; child rotates 90 degrees about z, with matrix form
  // on a second instance.
  std::string nodes = R"("nodes":[{"children":[1,2],"translation":[10,0,0],"scale":[2,2,2]},)"
                      R"({"mesh":0,"rotation":[0,0,0.7071067811865476,0.7071067811865476]},)"
                      R"({"mesh":0,"matrix":[1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,5,1]}])";
  Scene s = load_gltf(quad("trs", 5125, 4, nodes));
  EXPECT_EQ(s.mesh.triangle_count(), 4u);
  EXPECT_EQ(s.mesh_instances, 2u);
  // Instance 1: x' = 10 + 2 * (-y), y' = 2 * x: vertex (1,0,0) -> (10, 2, 0).
  EXPECT_NEAR(s.mesh.positions[1].x, 10.0f, 1e-5);
  EXPECT_NEAR(s.mesh.positions[1].y, 2.0f, 1e-5);
  // Instance 2: translated by (0,0,5) then the parent: (1,0,0) -> (12, 0, 10).
  EXPECT_NEAR(s.mesh.positions[5].x, 12.0f, 1e-5);
  EXPECT_NEAR(s.mesh.positions[5].z, 10.0f, 1e-5);
}

TEST(Gltf, ReadsPerspectiveCamerasWithTheirNodeTransforms) {
  // A camera node translated to (0, 0, 5) and turned 90 degrees about y: it looks down -x.
  // (Children of the mesh node, which the scene lists.)
  std::string nodes = R"("nodes":[{"mesh":0,"children":[1,2]},)"
                      R"({"camera":0,"translation":[0,0,5],"rotation":[0,0.7071067811865476,0,0.7071067811865476]},)"
                      R"({"camera":1}])";
  std::string cams = R"(,"cameras":[{"type":"perspective","name":"cam","perspective":{"yfov":0.5,"znear":0.1}},)"
                     R"({"type":"orthographic","orthographic":{"xmag":1,"ymag":1,"znear":0,"zfar":1}}])";
  Scene s = load_gltf(quad("camera", 5125, 4, nodes, cams));
  ASSERT_EQ(s.cameras.size(), 1u) << "the orthographic camera is skipped";
  EXPECT_EQ(s.cameras[0].name, "cam");
  EXPECT_FLOAT_EQ(s.cameras[0].yfov, 0.5f);
  EXPECT_NEAR(s.cameras[0].eye.z, 5.0f, 1e-5);
  EXPECT_NEAR(s.cameras[0].forward.x, -1.0f, 1e-5);
  EXPECT_NEAR(s.cameras[0].up.y, 1.0f, 1e-5);
}

TEST(Gltf, ZeroAreaTrianglesAreCountedAndDropped) {
  // Strip with a repeated vertex gives a zero-area triangle.
  Buf b;
  std::vector<float> pos = {0, 0, 0, 1, 0, 0, 1, 1, 0, 2, 2, 0};
  b.add(pos.data(), pos.size() * 4);
  std::vector<uint32_t> idx = {0, 1, 2, 0, 2, 3};  // second: (0,0),(1,1),(2,2) collinear
  b.add(idx.data(), idx.size() * 4);
  std::string j =
      R"({"asset":{"version":"2.0"},"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],)"
      R"("buffers":[{"byteLength":72}],"bufferViews":[{"buffer":0,"byteLength":48},{"buffer":0,"byteOffset":48,"byteLength":24}],)"
      R"("accessors":[{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3"},{"bufferView":1,"componentType":5125,"count":6,"type":"SCALAR"}]})";
  std::string path = test::temp_dir() + "/zero.glb";
  test::write_glb(path, j, b.bytes);
  Scene s = load_gltf(path);
  EXPECT_EQ(s.mesh.triangle_count(), 1u);
  EXPECT_EQ(s.report.zero_area_dropped, 1u);
}

TEST(Gltf, BrokenFilesGiveClearErrors) {
  std::string d = test::temp_dir();
  expect_error(d + "/does_not_exist.glb", "cannot open");
  test::write_text(d + "/bad_json.gltf", "{\"asset\": {\"version\": \"2.0\"}, \"meshes\": [");
  expect_error(d + "/bad_json.gltf", "malformed glTF");
  test::write_text(d + "/not_glb.glb", "this is not a glb");
  expect_error(d + "/not_glb.glb", "not a GLB");
  {
    // Truncated GLB: cut a valid file in half.
    std::string good = quad("good");
    std::ifstream f(good, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(f)), {});
    test::write_text(d + "/truncated.glb", bytes.substr(0, bytes.size() / 2));
    expect_error(d + "/truncated.glb", "malformed GLB: header says");
  }
  test::write_text(
      d + "/missing_buffer.gltf",
      R"({"asset":{"version":"2.0"},"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],)"
      R"("buffers":[{"byteLength":36,"uri":"nowhere.bin"}],"bufferViews":[{"buffer":0,"byteLength":36}],)"
      R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"}]})");
  expect_error(d + "/missing_buffer.gltf", "buffer 0: uri 'nowhere.bin' is not a readable file");
  expect_error(
      quad("draco", 5125, 4, "",
           R"(,"extensionsUsed":["KHR_draco_mesh_compression"],"extensionsRequired":["KHR_draco_mesh_compression"])"),
      "KHR_draco_mesh_compression");
  expect_error(quad("meshopt", 5125, 4, "", R"(,"extensionsRequired":["EXT_meshopt_compression"])"),
               "EXT_meshopt_compression");
  expect_error(quad("nan", 5125, 4, "", "", 0, std::nanf("")), "NaN/Inf");
  expect_error(quad("inf", 5125, 4, "", "", 0, INFINITY), "first: vertex 1");
  expect_error(quad("cycle", 5125, 4, R"("nodes":[{"mesh":0,"children":[0]}])"), "its own child (a cycle)");
}

TEST(Gltf, RejectsNonFloatPositionsAndBadIndices) {
  std::string d = test::temp_dir();
  std::string p = quad("u16pos");
  // Rewrite the POSITION component type to unsigned short (5123) in the JSON chunk (same length).
  {
    std::ifstream f(p, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(f)), {});
    size_t at = bytes.find(R"("componentType":5126)");
    ASSERT_NE(at, std::string::npos);
    bytes.replace(at, 20, R"("componentType":5123)");
    test::write_text(d + "/u16pos.glb", bytes);
    expect_error(d + "/u16pos.glb", "POSITION must be float VEC3");
  }
  {
    std::ifstream f(quad("badidx"), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(f)), {});
    // Make index 2 of the u32 index buffer point past the 4 vertices.
    std::vector<uint32_t> tri = {0, 1, 2, 0, 2, 3};
    std::string needle(reinterpret_cast<const char*>(tri.data()), 24);
    size_t at = bytes.find(needle);
    ASSERT_NE(at, std::string::npos);
    uint32_t big = 77;
    std::memcpy(&bytes[at + 8], &big, 4);
    test::write_text(d + "/badidx.glb", bytes);
    expect_error(d + "/badidx.glb", "index 77 at position 2 out of range (4 vertices)");
  }
}

TEST(Gltf, LoadsEverySharedSceneWithItsManifestCount) {
  std::string dir = test::scenes_dir();
  if (dir.empty()) GTEST_SKIP() << "../shared/scenes not found (set NKD_SCENES)";
  int scenes = 0;
  for (const SceneEntry& e : read_scene_manifest(dir)) {
    Scene s = load_gltf(e.path);
    EXPECT_EQ(s.mesh.triangle_count(), e.triangles) << e.file;
    EXPECT_EQ(s.report.zero_area_dropped, 0u) << e.file;
    EXPECT_TRUE(s.mesh.bounds().is_finite()) << e.file;
    ++scenes;
  }
  EXPECT_GE(scenes, 10);
}

// ---------------------------------------------------------------------------------------------
// Hostile files (issue 19): every one ends in an InputError naming the file and the problem,
// never a crash, a hang or an allocation sized by a lying count.

namespace {
std::string glb_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), {});
}
void put_u32(std::string& b, size_t at, uint32_t v) { std::memcpy(&b[at], &v, 4); }
uint32_t get_u32(const std::string& b, size_t at) {
  uint32_t v;
  std::memcpy(&v, &b[at], 4);
  return v;
}
// The quad's JSON with `from` replaced by `to` (padded with spaces to keep the chunk length).
std::string edit_json(const std::string& name, const std::string& from, const std::string& to) {
  std::string b = glb_bytes(quad(name + "_src"));
  const uint32_t jlen = get_u32(b, 12);
  std::string json = b.substr(20, jlen);
  size_t at = json.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  json.replace(at, from.size(), to);
  std::string out = b.substr(0, 20) + json + std::string((4 - json.size() % 4) % 4, ' ') + b.substr(20 + jlen);
  put_u32(out, 12, uint32_t((json.size() + 3) / 4 * 4));
  put_u32(out, 8, uint32_t(out.size()));
  std::string path = test::temp_dir() + "/" + name + ".glb";
  test::write_text(path, out);
  return path;
}
}  // namespace

TEST(GltfHostile, EveryTruncationIsAnErrorNotACrash) {
  const std::string good = glb_bytes(quad("trunc_src"));
  const std::string path = test::temp_dir() + "/trunc.glb";
  for (size_t n = 0; n < good.size(); ++n) {
    test::write_text(path, good.substr(0, n));
    std::string e = error_of(path);
    EXPECT_NE(e.find(path), std::string::npos) << "cut at " << n << ": " << e;
  }
}

TEST(GltfHostile, LyingContainerLengths) {
  const std::string good = glb_bytes(quad("len_src"));
  const std::string d = test::temp_dir();
  struct Case {
    const char* name;
    size_t at;
    uint32_t value;
    const char* fragment;
  } cases[] = {{"big_total", 8, 0xfffffff0u, "header says"},   {"small_total", 8, 12, "below 20"},
               {"big_json", 12, 0xfffffff0u, "JSON chunk of"}, {"zero_json", 12, 0, "JSON chunk of 0"},
               {"json_type", 16, 0x12345678u, "not JSON"},     {"version", 4, 1, "version 1"}};
  for (const Case& c : cases) {
    std::string b = good;
    put_u32(b, c.at, c.value);
    test::write_text(d + "/" + c.name + ".glb", b);
    expect_error(d + "/" + c.name + ".glb", c.fragment);
  }
  // The BIN chunk: its length past the file, its header cut off, a wrong type.
  const size_t bin = 20 + get_u32(good, 12);
  std::string b = good;
  put_u32(b, bin, 0x7ffffff0u);
  test::write_text(d + "/big_bin.glb", b);
  expect_error(d + "/big_bin.glb", "BIN chunk of");
  b = good;
  put_u32(b, bin + 4, 0x11111111u);
  test::write_text(d + "/bin_type.glb", b);
  expect_error(d + "/bin_type.glb", "is not BIN");
  b = good.substr(0, bin + 4);
  put_u32(b, 8, uint32_t(b.size()));
  test::write_text(d + "/bin_header.glb", b);
  expect_error(d + "/bin_header.glb", "BIN chunk header");
}

TEST(GltfHostile, WrappedOffsetsAndCountsAreCaughtWithoutOverflow) {
  // Accessor and buffer-view offsets and counts near 2^64 / 2^32: the sums wrap if computed
  // naively (the old check did), so each is checked in steps.
  expect_error(edit_json("acc_count", R"("count":4,"type":"VEC3")", R"("count":200000000,"type":"VEC3")"),
               "elements of stride");
  expect_error(edit_json("acc_offset", R"("componentType":5126,"count":4)",
                         R"("byteOffset":18446744073709551600,"componentType":5126,"count":4)"),
               "accessor 0");
  expect_error(edit_json("bv_offset", R"("bufferViews":[{"buffer":0,"byteOffset":0)",
                         R"("bufferViews":[{"buffer":0,"byteOffset":18446744073709551600)"),
               "past its buffer");
  expect_error(edit_json("bv_length", R"("byteLength":48)", R"("byteLength":4294967295)"), "past its buffer");
  expect_error(edit_json("stride", R"("byteLength":48})", R"("byteLength":48,"byteStride":4294967295})"), "byteStride");
  expect_error(edit_json("buf_length", R"("buffers":[{"byteLength":)", R"("buffers":[{"byteLength":999999999,"x":)"),
               "exceeds the");
}

TEST(GltfHostile, NodeGraphsThatAreNotForests) {
  expect_error(quad("self", 5125, 4, R"("nodes":[{"mesh":0,"children":[0]}])"), "its own child");
  expect_error(quad("two_cycle", 5125, 4, R"("nodes":[{"mesh":0,"children":[1]},{"children":[0]}])"), "is not a root");
  // A DAG: node 1 shared by two parents (walked path by path it doubles per level).
  expect_error(quad("dag", 5125, 4, R"("nodes":[{"children":[1,2]},{"mesh":0,"children":[2]},{"mesh":0}])"),
               "has two parents");
  expect_error(quad("child_range", 5125, 4, R"("nodes":[{"mesh":0,"children":[7]}])"), "child 7 out of range");
  expect_error(quad("root_range", 5125, 4, R"("nodes":[{"mesh":0}],"scenes":[{"nodes":[3]}])"), "out of range");
  expect_error(quad("root_twice", 5125, 4, R"("nodes":[{"mesh":0}],"scenes":[{"nodes":[0,0]}])"), "listed twice");
  expect_error(quad("mesh_range", 5125, 4, R"("nodes":[{"mesh":5}])"), "mesh 5 out of range");
}

TEST(GltfHostile, DeepChainLoadsWithoutRecursion) {
  // 200,000 nested nodes, the mesh at the bottom: legal glTF; the walk uses no call stack.
  std::ostringstream n;
  const int depth = 200000;
  n << R"("nodes":[)";
  for (int i = 0; i < depth; ++i) n << (i ? "," : "") << R"({"children":[)" << i + 1 << "]}";
  n << R"(,{"mesh":0}])";
  Scene s = load_gltf(quad("deep_chain", 5125, 4, n.str()));
  EXPECT_EQ(s.mesh.triangle_count(), 2u);
}

TEST(GltfHostile, DeepJsonAndHugeInstancingAreRefused) {
  std::string deep = std::string(100000, '[') + std::string(100000, ']');
  expect_error(quad("deep_json", 5125, 4, "", R"(,"extras":)" + deep), "nested deeper than");
  // 300,000 instances of a mesh of 1,024 primitives over the quad's accessors: a 4 MB file that
  // names 614M triangles. Refused from the counts, before any vertex is allocated.
  std::ostringstream nodes, roots, prims;
  nodes << R"("nodes":[)";
  roots << R"("scenes":[{"nodes":[)";
  for (int i = 0; i < 300000; ++i) nodes << (i ? "," : "") << R"({"mesh":0})", roots << (i ? "," : "") << i;
  for (int i = 0; i < 1024; ++i) prims << (i ? "," : "") << R"({"attributes":{"POSITION":0},"indices":1})";
  std::string path = edit_json("instances", R"("scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)",
                               roots.str() + "]}]," + nodes.str() + "],");
  std::string b = glb_bytes(path);
  path = edit_json("instances2", R"("scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)",
                   roots.str() + "]}]," + nodes.str() + "],");
  // Point mesh 0 at 1,024 primitives.
  std::string e;
  {
    std::string p2 = test::temp_dir() + "/instances3.glb";
    std::string src = glb_bytes(path);
    const uint32_t jlen = get_u32(src, 12);
    std::string json = src.substr(20, jlen);
    size_t at = json.find(R"("meshes":[{"primitives":[)");
    ASSERT_NE(at, std::string::npos);
    size_t close = json.find("]}]", at);
    json.replace(at, close - at, std::string(R"("meshes":[{"primitives":[)") + prims.str());
    std::string out = src.substr(0, 20) + json + std::string((4 - json.size() % 4) % 4, ' ') + src.substr(20 + jlen);
    put_u32(out, 12, uint32_t((json.size() + 3) / 4 * 4));
    put_u32(out, 8, uint32_t(out.size()));
    test::write_text(p2, out);
    expect_error(p2, "mesh instances exceed");
  }
  (void)b;
  (void)e;
}

TEST(GltfHostile, BadBuffersAndUris) {
  const std::string d = test::temp_dir();
  const std::string head =
      R"({"asset":{"version":"2.0"},"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],)"
      R"("bufferViews":[{"buffer":0,"byteLength":36}],"accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"}],)";
  test::write_text(d + "/uri_dot.gltf", head + R"("buffers":[{"byteLength":36,"uri":"."}]})");
  expect_error(d + "/uri_dot.gltf", "is not a readable file");
  test::write_text(d + "/uri_dev.gltf", head + R"("buffers":[{"byteLength":36,"uri":"/dev/zero"}]})");
  expect_error(d + "/uri_dev.gltf", "is not a readable file");
  test::write_text(d + "/short.bin", std::string(12, '\0'));
  test::write_text(d + "/uri_short.gltf", head + R"("buffers":[{"byteLength":36,"uri":"short.bin"}]})");
  expect_error(d + "/uri_short.gltf", "has 12 bytes, byteLength says 36");
  test::write_text(d + "/no_uri.gltf", head + R"("buffers":[{"byteLength":36}]})");
  expect_error(d + "/no_uri.gltf", "no uri");
  test::write_text(d + "/neg_len.gltf", head + R"("buffers":[{"byteLength":-5,"uri":"short.bin"}]})");
  expect_error(d + "/neg_len.gltf", "byteLength missing or not a non-negative integer");
  test::write_text(d + "/buffers_obj.gltf", head + R"("buffers":{"a":1}})");
  expect_error(d + "/buffers_obj.gltf", "'buffers' is not an array");
  test::write_text(d + "/array.gltf", "[1,2,3]");
  expect_error(d + "/array.gltf", "not an object");
  test::write_text(d + "/empty.gltf", "");
  expect_error(d + "/empty.gltf", "empty file");
  std::filesystem::create_directories(d + "/folder.glb");
  expect_error(d + "/folder.glb", "not a regular file");
  test::write_text(d + "/png.glb", std::string("\x89PNG\r\n\x1a\n", 8) + std::string(100, 'x'));
  expect_error(d + "/png.glb", "not a GLB");
}

TEST(GltfHostile, BadTransformsAndModes) {
  // A zero matrix collapses every triangle; a NaN matrix makes every vertex NaN.
  expect_error(quad("zero_matrix", 5125, 4, R"("nodes":[{"mesh":0,"matrix":[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0]}])"),
               "no usable triangles");
  expect_error(quad("zero_scale", 5125, 4, R"("nodes":[{"mesh":0,"scale":[0,0,0]}])"), "no usable triangles");
  expect_error(quad("huge_scale", 5125, 4, R"("nodes":[{"mesh":0,"scale":[1e300,1e300,1e300]}])"), "NaN/Inf");
  expect_error(quad("points_mode", 5125, 0), "no usable triangles");
  expect_error(quad("bad_mode", 5125, 99), "no usable triangles");
}
