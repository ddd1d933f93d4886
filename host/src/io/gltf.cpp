// SPDX-License-Identifier: MIT
// glTF loading. tinygltf parses; everything it does not check (strides, ranges, modes, transform
// chains) is checked here so a bad file gives an InputError instead of a wrong scene or a crash.
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include "nkd/io/gltf.h"

#include <tiny_gltf.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <nlohmann/json.hpp>

#include "nkd/core/error.h"

namespace nkd {
namespace {

// Limits on what a file may make us allocate (indices are 32-bit; 3 GiB of vertices).
constexpr size_t kMaxVertices = size_t(1) << 28, kMaxTriangles = size_t(1) << 28;
// JSON limits checked before any parser runs (tinygltf's and nlohmann's parsers recurse).
constexpr size_t kMaxJsonDepth = 128, kMaxJsonBytes = size_t(256) << 20;
constexpr uint64_t kMaxFileBytes = uint64_t(3) << 30;  // tinygltf takes sizes as unsigned int

// Images are not needed: accept any image without decoding it.
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

glm::dmat4 local_transform(const tinygltf::Node& node) {
  if (node.matrix.size() == 16) return glm::make_mat4(node.matrix.data());
  glm::dmat4 m(1.0);
  if (node.translation.size() == 3)
    m = glm::translate(m, glm::dvec3(node.translation[0], node.translation[1], node.translation[2]));
  if (node.rotation.size() == 4) {
    // glTF stores quaternions as (x, y, z, w); glm's constructor takes (w, x, y, z).
    glm::dquat q(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
    m = m * glm::mat4_cast(q);
  }
  if (node.scale.size() == 3) m = glm::scale(m, glm::dvec3(node.scale[0], node.scale[1], node.scale[2]));
  return m;
}

class Loader {
 public:
  Loader(const std::string& path, const tinygltf::Model& model, Scene& scene)
      : path_(path), model_(model), scene_(scene) {}

  void run() {
    // glTF node graphs are forests: every node has at most one parent, and a scene lists roots.
    // Checked first, so the walk below visits each node once (no cycle, no exponential DAG).
    const size_t nn = model_.nodes.size();
    std::vector<int> parent(nn, -1);
    for (size_t i = 0; i < nn; ++i)
      for (int c : model_.nodes[i].children) {
        if (c < 0 || size_t(c) >= nn)
          fail("node " + std::to_string(i) + ": child " + std::to_string(c) + " out of range (" + std::to_string(nn) +
               " nodes)");
        if (size_t(c) == i) fail("node " + std::to_string(i) + " is its own child (a cycle)");
        if (parent[size_t(c)] >= 0)
          fail("node " + std::to_string(c) + " has two parents (nodes " + std::to_string(parent[size_t(c)]) + " and " +
               std::to_string(i) + "): node graphs must be trees");
        parent[size_t(c)] = int(i);
      }
    std::vector<int> roots;
    if (!model_.scenes.empty()) {
      int s = model_.defaultScene >= 0 ? model_.defaultScene : 0;
      if (s >= int(model_.scenes.size())) fail("defaultScene " + std::to_string(s) + " out of range");
      roots = model_.scenes[size_t(s)].nodes;
      std::vector<char> listed(nn, 0);
      for (int r : roots) {
        if (r < 0 || size_t(r) >= nn)
          fail("scene " + std::to_string(s) + ": node " + std::to_string(r) + " out of range (" + std::to_string(nn) +
               " nodes)");
        if (parent[size_t(r)] >= 0)
          fail("scene " + std::to_string(s) + ": node " + std::to_string(r) + " is not a root (child of node " +
               std::to_string(parent[size_t(r)]) + ")");
        if (listed[size_t(r)]++) fail("scene " + std::to_string(s) + ": node " + std::to_string(r) + " listed twice");
      }
    } else {
      // No scenes: every node that is nobody's child is a root.
      for (size_t i = 0; i < nn; ++i)
        if (parent[i] < 0) roots.push_back(int(i));
    }
    check_instanced_size(roots);
    // Depth-first with an explicit stack: a chain of a million nodes needs no call stack. A node
    // on a cycle has a parent, so no root reaches it and it is never visited.
    std::vector<std::pair<int, glm::dmat4>> stack;
    for (size_t k = roots.size(); k-- > 0;) stack.emplace_back(roots[k], glm::dmat4(1.0));
    while (!stack.empty()) {
      auto [index, parent_world] = stack.back();
      stack.pop_back();
      const tinygltf::Node& node = model_.nodes[size_t(index)];
      const glm::dmat4 world = parent_world * local_transform(node);
      visit(index, node, world);
      for (size_t k = node.children.size(); k-- > 0;) stack.emplace_back(node.children[k], world);
    }
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw InputError(path_, what); }

  // Instancing multiplies geometry: a small file can name billions of triangles. The totals
  // over every instance are counted from the accessors first, and refused before anything is
  // allocated (indices must also fit 32 bits).
  void check_instanced_size(const std::vector<int>& roots) const {
    uint64_t vertices = 0, indices = 0, instances = 0;
    std::vector<int> stack(roots.rbegin(), roots.rend());
    auto count_of = [&](int accessor) -> uint64_t {
      return accessor >= 0 && size_t(accessor) < model_.accessors.size() ? model_.accessors[size_t(accessor)].count : 0;
    };
    while (!stack.empty()) {
      const tinygltf::Node& node = model_.nodes[size_t(stack.back())];
      stack.pop_back();
      if (node.mesh >= 0 && size_t(node.mesh) < model_.meshes.size()) {
        ++instances;
        for (const auto& prim : model_.meshes[size_t(node.mesh)].primitives) {
          auto it = prim.attributes.find("POSITION");
          const uint64_t nv = it == prim.attributes.end() ? 0 : count_of(it->second);
          vertices += nv;
          indices += prim.indices >= 0 ? count_of(prim.indices) : nv;
        }
        if (vertices > kMaxVertices || indices > 3 * uint64_t(kMaxTriangles))
          fail("the scene's " + std::to_string(instances) + "+ mesh instances exceed " + std::to_string(kMaxVertices) +
               " vertices or " + std::to_string(kMaxTriangles) + " triangles");
      }
      for (auto c = node.children.rbegin(); c != node.children.rend(); ++c) stack.push_back(*c);
    }
  }

  void visit(int node_index, const tinygltf::Node& node, const glm::dmat4& world) {
    if (node.mesh >= 0) {
      if (size_t(node.mesh) >= model_.meshes.size())
        fail("node " + std::to_string(node_index) + ": mesh " + std::to_string(node.mesh) + " out of range");
      ++scene_.mesh_instances;
      const auto& mesh = model_.meshes[size_t(node.mesh)];
      for (size_t p = 0; p < mesh.primitives.size(); ++p)
        add_primitive(mesh.primitives[p], world,
                      "mesh " + std::to_string(node.mesh) + " primitive " + std::to_string(p));
    }
    if (node.camera >= 0 && size_t(node.camera) < model_.cameras.size() &&
        model_.cameras[size_t(node.camera)].type == "perspective") {
      // glTF cameras look down their local -z with +y up.
      const auto& cam = model_.cameras[size_t(node.camera)];
      SceneCamera c;
      c.name = cam.name.empty() ? "camera" + std::to_string(node.camera) : cam.name;
      c.eye = Vec3(world * glm::dvec4(0, 0, 0, 1));
      c.forward = Vec3(glm::normalize(glm::dvec3(world * glm::dvec4(0, 0, -1, 0))));
      c.up = Vec3(glm::normalize(glm::dvec3(world * glm::dvec4(0, 1, 0, 0))));
      c.yfov = float(cam.perspective.yfov);
      bool ok = c.yfov > 0.0f && c.yfov < 3.1f;
      for (int a = 0; a < 3; ++a)
        ok = ok && std::isfinite(c.eye[a]) && std::isfinite(c.forward[a]) && std::isfinite(c.up[a]);
      if (ok) scene_.cameras.push_back(c);
    }
  }

  // Byte pointer to element i of an accessor, with every range checked against the buffer.
  struct View {
    const unsigned char* base = nullptr;
    size_t stride = 0, count = 0;
  };
  View view_of(int accessor_index, const std::string& where, size_t elem_size) const {
    if (accessor_index < 0 || size_t(accessor_index) >= model_.accessors.size())
      fail(where + ": accessor " + std::to_string(accessor_index) + " out of range");
    const auto& acc = model_.accessors[size_t(accessor_index)];
    if (acc.sparse.isSparse) fail(where + ": sparse accessors are not supported");
    if (acc.bufferView < 0 || size_t(acc.bufferView) >= model_.bufferViews.size())
      fail(where + ": accessor " + std::to_string(accessor_index) + " has no buffer view");
    const auto& bv = model_.bufferViews[size_t(acc.bufferView)];
    if (bv.buffer < 0 || size_t(bv.buffer) >= model_.buffers.size())
      fail(where + ": buffer view " + std::to_string(acc.bufferView) + " has no buffer");
    const auto& buf = model_.buffers[size_t(bv.buffer)];
    View v;
    v.count = acc.count;
    v.stride = bv.byteStride ? bv.byteStride : elem_size;
    if (v.stride < elem_size) fail(where + ": byte stride " + std::to_string(v.stride) + " below element size");
    // Every range in overflow-safe steps: the view inside its buffer, then the accessor's first
    // byte and its last element inside the view (no sum or product that can wrap).
    const size_t size = buf.data.size();
    auto past = [&](const std::string& what) {
      fail(where + ": accessor " + std::to_string(accessor_index) + " " + what + " (buffer " +
           std::to_string(bv.buffer) + " has " + std::to_string(size) + " bytes; missing or truncated buffer?)");
    };
    if (bv.byteOffset > size || bv.byteLength > size - bv.byteOffset)
      past("uses buffer view " + std::to_string(acc.bufferView) + " at byte " + std::to_string(bv.byteOffset) + " + " +
           std::to_string(bv.byteLength) + ", past its buffer");
    if (acc.count > 0) {
      if (acc.byteOffset > bv.byteLength || elem_size > bv.byteLength - acc.byteOffset)
        past("starts at byte " + std::to_string(acc.byteOffset) + " of a " + std::to_string(bv.byteLength) +
             "-byte view");
      const size_t room = bv.byteLength - acc.byteOffset - elem_size;  // bytes after the first element
      if (acc.count - 1 > room / v.stride)
        past("reads " + std::to_string(acc.count) + " elements of stride " + std::to_string(v.stride) +
             " past the end of its " + std::to_string(bv.byteLength) + "-byte view");
    }
    const size_t start = bv.byteOffset + (acc.count > 0 ? acc.byteOffset : 0);
    v.base = buf.data.data() + start;
    return v;
  }

  void add_primitive(const tinygltf::Primitive& prim, const glm::dmat4& world, const std::string& where) {
    int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
    if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      ++scene_.report.non_triangle_skipped;
      return;
    }
    auto it = prim.attributes.find("POSITION");
    if (it == prim.attributes.end()) fail(where + ": no POSITION attribute");
    if (it->second < 0 || size_t(it->second) >= model_.accessors.size())
      fail(where + ": POSITION accessor " + std::to_string(it->second) + " out of range");
    const auto& pacc = model_.accessors[size_t(it->second)];
    if (pacc.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT || pacc.type != TINYGLTF_TYPE_VEC3)
      fail(where + ": POSITION must be float VEC3 (component type " + std::to_string(pacc.componentType) + ", type " +
           std::to_string(pacc.type) + ")");
    if (pacc.normalized) fail(where + ": normalized POSITION is not supported");
    View pv = view_of(it->second, where + " POSITION", 12);

    const size_t base = scene_.mesh.positions.size();
    // Transformed positions, appended to the scene.
    for (size_t i = 0; i < pv.count; ++i) {
      float xyz[3];
      std::memcpy(xyz, pv.base + i * pv.stride, 12);
      glm::dvec4 p = world * glm::dvec4(xyz[0], xyz[1], xyz[2], 1.0);
      scene_.mesh.positions.emplace_back(float(p.x), float(p.y), float(p.z));
    }

    // Index list (explicit or implicit 0..n-1).
    std::vector<uint32_t> idx;
    if (prim.indices >= 0) {
      if (size_t(prim.indices) >= model_.accessors.size())
        fail(where + ": index accessor " + std::to_string(prim.indices) + " out of range");
      const auto& iacc = model_.accessors[size_t(prim.indices)];
      size_t size = iacc.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE    ? 1
                    : iacc.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ? 2
                    : iacc.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT   ? 4
                                                                                   : 0;
      if (size == 0 || iacc.type != TINYGLTF_TYPE_SCALAR)
        fail(where + ": indices must be unsigned byte, short or int scalars (component type " +
             std::to_string(iacc.componentType) + ")");
      View iv = view_of(prim.indices, where + " indices", size);
      idx.resize(iv.count);
      for (size_t i = 0; i < iv.count; ++i) {
        const unsigned char* p = iv.base + i * iv.stride;
        uint32_t v = 0;
        if (size == 1)
          v = p[0];
        else if (size == 2) {
          uint16_t s;
          std::memcpy(&s, p, 2);
          v = s;
        } else
          std::memcpy(&v, p, 4);
        if (v >= pv.count)
          fail(where + ": index " + std::to_string(v) + " at position " + std::to_string(i) + " out of range (" +
               std::to_string(pv.count) + " vertices)");
        idx[i] = v;
      }
    } else {
      idx.resize(pv.count);
      for (size_t i = 0; i < pv.count; ++i) idx[i] = uint32_t(i);
    }

    // Triangles from the primitive's mode.
    auto add = [&](uint32_t a, uint32_t b, uint32_t c) {
      scene_.mesh.triangles.emplace_back(uint32_t(base + a), uint32_t(base + b), uint32_t(base + c));
      ++scene_.report.input_triangles;
    };
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      for (size_t i = 0; i + 2 < idx.size(); i += 3) add(idx[i], idx[i + 1], idx[i + 2]);
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      // Every other triangle swaps two vertices to keep a consistent winding.
      for (size_t i = 0; i + 2 < idx.size(); ++i)
        i % 2 == 0 ? add(idx[i], idx[i + 1], idx[i + 2]) : add(idx[i + 1], idx[i], idx[i + 2]);
    } else {
      for (size_t i = 1; i + 1 < idx.size(); ++i) add(idx[0], idx[i], idx[i + 1]);
    }
  }

  const std::string& path_;
  const tinygltf::Model& model_;
  Scene& scene_;
};

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Nesting depth of a JSON text outside strings; the first byte offset where it passes `limit`,
// or npos.
size_t json_too_deep(const char* text, size_t n, size_t limit) {
  size_t depth = 0;
  bool in_string = false;
  for (size_t i = 0; i < n; ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\')
        ++i;  // skip the escaped character
      else if (c == '"')
        in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > limit) return i;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return std::string::npos;
}

uint32_t read_u32(const unsigned char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);  // GLB is little-endian, as every platform this builds on
  return v;
}

// The GLB container (header, JSON chunk, optional BIN chunk), checked before tinygltf sees it:
// its own BIN bound check leaves out the chunk header. Returns the JSON chunk.
std::string glb_json(const std::string& path, const std::vector<unsigned char>& f, size_t* bin_length) {
  auto bad = [&](const std::string& what) { throw InputError(path, "malformed GLB: " + what); };
  if (f.size() < 20) bad("file of " + std::to_string(f.size()) + " bytes, shorter than the 20-byte header");
  const uint32_t version = read_u32(&f[4]), length = read_u32(&f[8]);
  if (version != 2) bad("version " + std::to_string(version) + " (expected 2)");
  if (length > f.size())
    bad("header says " + std::to_string(length) + " bytes, the file has " + std::to_string(f.size()));
  if (length < 20) bad("header length " + std::to_string(length) + " below 20");
  const uint64_t json_len = read_u32(&f[12]), json_type = read_u32(&f[16]);
  if (json_type != 0x4E4F534Au)
    bad("first chunk is not JSON (type 0x" +
        [&] {
          char h[16];
          std::snprintf(h, sizeof h, "%08x", unsigned(json_type));
          return std::string(h);
        }() +
        ")");
  if (json_len == 0 || 20 + json_len > length)
    bad("JSON chunk of " + std::to_string(json_len) + " bytes at byte 20 does not fit in " + std::to_string(length));
  *bin_length = 0;
  const uint64_t next = 20 + json_len;
  if (next < length) {
    if (next + 8 > length) bad("BIN chunk header at byte " + std::to_string(next) + " is truncated");
    const uint64_t bin_len = read_u32(&f[next]), bin_type = read_u32(&f[next + 4]);
    if (bin_type != 0x004E4942u) bad("second chunk at byte " + std::to_string(next) + " is not BIN");
    if (next + 8 + bin_len > length)
      bad("BIN chunk of " + std::to_string(bin_len) + " bytes at byte " + std::to_string(next + 8) + " runs past the " +
          std::to_string(length) + "-byte file");
    *bin_length = size_t(bin_len);
  }
  return std::string(reinterpret_cast<const char*>(&f[20]), size_t(json_len));
}

// Buffers as the JSON states them, checked before tinygltf loads them: an external URI must name
// a regular file of at least byteLength bytes (not a folder, a device or a missing file), a GLB's
// buffer without URI must fit the BIN chunk.
void check_buffers(const std::string& path, const std::string& json_text, bool glb, size_t bin_length) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json_text);
  } catch (const std::exception& e) {
    throw InputError(path, std::string("malformed glTF JSON (") + e.what() + ")");
  }
  if (!j.is_object()) throw InputError(path, "malformed glTF: the JSON is not an object");
  if (!j.contains("buffers")) return;
  if (!j["buffers"].is_array()) throw InputError(path, "malformed glTF: 'buffers' is not an array");
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  for (size_t i = 0; i < j["buffers"].size(); ++i) {
    const nlohmann::json& b = j["buffers"][i];
    const std::string where = "buffer " + std::to_string(i);
    if (!b.is_object() || !b.contains("byteLength") || !b["byteLength"].is_number_unsigned())
      throw InputError(path, where + ": byteLength missing or not a non-negative integer");
    const uint64_t len = b["byteLength"].get<uint64_t>();
    if (!b.contains("uri")) {
      if (!glb || i != 0) throw InputError(path, where + ": no uri (only a GLB's first buffer may omit it)");
      if (len > bin_length)
        throw InputError(path, where + ": byteLength " + std::to_string(len) + " exceeds the " +
                                   std::to_string(bin_length) + "-byte BIN chunk");
      continue;
    }
    if (!b["uri"].is_string()) throw InputError(path, where + ": uri is not a string");
    const std::string uri = b["uri"].get<std::string>();
    if (uri.rfind("data:", 0) == 0) continue;  // embedded; tinygltf decodes and checks it
    const std::filesystem::path file = dir / uri;
    std::error_code ec;
    if (uri.empty() || !std::filesystem::is_regular_file(file, ec))
      throw InputError(path, where + ": uri '" + uri + "' is not a readable file (" + file.string() + ")");
    const uint64_t have = std::filesystem::file_size(file, ec);
    if (ec || have < len)
      throw InputError(path, where + ": '" + uri + "' has " + std::to_string(have) + " bytes, byteLength says " +
                                 std::to_string(len));
  }
}

}  // namespace

Scene load_gltf(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw InputError(path, "cannot open file (no such file)");
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(path, "not a regular file (a folder or a device?)");
  const uint64_t fsize = std::filesystem::file_size(path, ec);
  if (ec) throw InputError(path, "cannot read the file size");
  if (fsize > kMaxFileBytes)
    throw InputError(path, "file of " + std::to_string(fsize) + " bytes is above the 3 GiB limit");
  std::vector<unsigned char> bytes(fsize);
  {
    std::ifstream f(path, std::ios::binary);
    if (!f || (fsize && !f.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(fsize))))
      throw InputError(path, "cannot open file");
  }
  if (bytes.empty()) throw InputError(path, "empty file");
  // Decide by content, not extension: a GLB starts with the magic "glTF".
  const bool binary = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  if (!binary && ends_with(path, ".glb")) throw InputError(path, "not a GLB file (no glTF magic)");
  size_t bin_length = 0;
  const std::string json_text = binary ? glb_json(path, bytes, &bin_length) : std::string(bytes.begin(), bytes.end());
  if (json_text.size() > kMaxJsonBytes)
    throw InputError(path, "JSON of " + std::to_string(json_text.size()) + " bytes is above the 256 MiB limit");
  const size_t deep = json_too_deep(json_text.data(), json_text.size(), kMaxJsonDepth);
  if (deep != std::string::npos)
    throw InputError(path, "JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels (at byte " +
                               std::to_string(deep) + " of the JSON)");
  check_buffers(path, json_text, binary, bin_length);

  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const std::string base_dir = std::filesystem::path(path).parent_path().string();
  bool ok =
      binary ? loader.LoadBinaryFromMemory(&model, &err, &warn, bytes.data(), unsigned(bytes.size()), base_dir)
             : loader.LoadASCIIFromString(&model, &err, &warn, json_text.data(), unsigned(json_text.size()), base_dir);
  if (!ok) {
    while (!err.empty() && (err.back() == '\n' || err.back() == '\r')) err.pop_back();
    throw InputError(path, "malformed glTF (" + (err.empty() ? std::string("parse failed") : err) + ")");
  }
  for (const std::string& ext : model.extensionsRequired) {
    if (ext == "KHR_mesh_quantization") continue;  // only widens accessor types; checked per accessor
    throw InputError(
        path, "required extension " + ext + " is not supported (Draco / meshopt compressed meshes cannot be decoded)");
  }
  Scene scene;
  scene.path = path;
  Loader(path, model, scene).run();
  validate_mesh(scene.mesh, path, scene.report);
  if (scene.mesh.triangles.empty())
    throw InputError(path, "no usable triangles (" + std::to_string(scene.report.input_triangles) + " read, " +
                               std::to_string(scene.report.zero_area_dropped) + " of zero area)");
  return scene;
}

}  // namespace nkd
