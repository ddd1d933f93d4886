// SPDX-License-Identifier: MIT
// glTF loading. tinygltf parses; everything it does not check (strides, ranges, modes, transform
// chains) is checked here so a bad file gives an InputError instead of a wrong scene or a crash.
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include "nkd/io/gltf.h"

#include <tiny_gltf.h>

#include <cmath>
#include <fstream>
#include <cstring>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>

#include "nkd/core/error.h"

namespace nkd {
namespace {

// Images are not needed: accept any image without decoding it.
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int,
                const unsigned char*, int, void*) {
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
  if (node.scale.size() == 3)
    m = glm::scale(m, glm::dvec3(node.scale[0], node.scale[1], node.scale[2]));
  return m;
}

class Loader {
 public:
  Loader(const std::string& path, const tinygltf::Model& model, Scene& scene)
      : path_(path), model_(model), scene_(scene) {}

  void run() {
    std::vector<int> roots;
    if (!model_.scenes.empty()) {
      int s = model_.defaultScene >= 0 ? model_.defaultScene : 0;
      if (s >= int(model_.scenes.size())) fail("defaultScene " + std::to_string(s) + " out of range");
      roots = model_.scenes[size_t(s)].nodes;
    } else {
      // No scenes: every node that is nobody's child is a root.
      std::vector<bool> child(model_.nodes.size(), false);
      for (const auto& n : model_.nodes)
        for (int c : n.children)
          if (c >= 0 && size_t(c) < child.size()) child[size_t(c)] = true;
      for (size_t i = 0; i < model_.nodes.size(); ++i)
        if (!child[i]) roots.push_back(int(i));
    }
    for (int r : roots) visit(r, glm::dmat4(1.0), 0);
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw InputError(path_, what); }

  void visit(int node_index, const glm::dmat4& parent, int depth) {
    if (node_index < 0 || size_t(node_index) >= model_.nodes.size())
      fail("node " + std::to_string(node_index) + " out of range (" +
           std::to_string(model_.nodes.size()) + " nodes)");
    // glTF node graphs are trees; a depth beyond the node count means a cycle.
    if (size_t(depth) > model_.nodes.size()) fail("node hierarchy has a cycle");
    const tinygltf::Node& node = model_.nodes[size_t(node_index)];
    glm::dmat4 world = parent * local_transform(node);
    if (node.mesh >= 0) {
      if (size_t(node.mesh) >= model_.meshes.size())
        fail("node " + std::to_string(node_index) + ": mesh " + std::to_string(node.mesh) + " out of range");
      ++scene_.mesh_instances;
      const auto& mesh = model_.meshes[size_t(node.mesh)];
      for (size_t p = 0; p < mesh.primitives.size(); ++p)
        add_primitive(mesh.primitives[p], world, "mesh " + std::to_string(node.mesh) + " primitive " + std::to_string(p));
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
      for (int a = 0; a < 3; ++a) ok = ok && std::isfinite(c.eye[a]) && std::isfinite(c.forward[a]) && std::isfinite(c.up[a]);
      if (ok) scene_.cameras.push_back(c);
    }
    for (int c : node.children) visit(c, world, depth + 1);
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
    size_t start = bv.byteOffset + acc.byteOffset;
    size_t need = acc.count == 0 ? 0 : acc.byteOffset + (acc.count - 1) * v.stride + elem_size;
    if (need > bv.byteLength || bv.byteOffset + bv.byteLength > buf.data.size())
      fail(where + ": accessor " + std::to_string(accessor_index) + " reads past its buffer (" +
           std::to_string(buf.data.size()) + " bytes, missing or truncated buffer?)");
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
      fail(where + ": POSITION must be float VEC3 (component type " + std::to_string(pacc.componentType) +
           ", type " + std::to_string(pacc.type) + ")");
    if (pacc.normalized) fail(where + ": normalized POSITION is not supported");
    View pv = view_of(it->second, where + " POSITION", 12);

    // Transformed positions, appended to the scene.
    size_t base = scene_.mesh.positions.size();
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
        if (size == 1) v = p[0];
        else if (size == 2) { uint16_t s; std::memcpy(&s, p, 2); v = s; }
        else std::memcpy(&v, p, 4);
        if (v >= pv.count)
          fail(where + ": index " + std::to_string(v) + " at position " + std::to_string(i) +
               " out of range (" + std::to_string(pv.count) + " vertices)");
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

}  // namespace

Scene load_gltf(const std::string& path) {
  {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw InputError(path, "cannot open file");
  }
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  // Decide by content, not extension: a GLB starts with the magic "glTF".
  char magic[4] = {0, 0, 0, 0};
  {
    std::ifstream f(path, std::ios::binary);
    f.read(magic, 4);
  }
  bool binary = std::string(magic, 4) == "glTF";
  if (!binary && ends_with(path, ".glb")) throw InputError(path, "not a GLB file (no glTF magic)");
  bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                   : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  if (!ok) {
    while (!err.empty() && (err.back() == '\n' || err.back() == '\r')) err.pop_back();
    throw InputError(path, "malformed glTF (" + (err.empty() ? std::string("parse failed") : err) + ")");
  }
  for (const std::string& ext : model.extensionsRequired) {
    if (ext == "KHR_mesh_quantization") continue;  // only widens accessor types; checked per accessor
    throw InputError(path, "required extension " + ext + " is not supported (Draco / meshopt compressed meshes cannot be decoded)");
  }
  Scene scene;
  scene.path = path;
  Loader(path, model, scene).run();
  validate_mesh(scene.mesh, path, scene.report);
  if (scene.mesh.triangles.empty())
    throw InputError(path, "no usable triangles (" + std::to_string(scene.report.input_triangles) +
                               " read, " + std::to_string(scene.report.zero_area_dropped) + " of zero area)");
  return scene;
}

}  // namespace nkd
