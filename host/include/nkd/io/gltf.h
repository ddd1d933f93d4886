// SPDX-License-Identifier: MIT
// glTF 2.0 scenes (.gltf and .glb) through tinygltf: every mesh of the default scene with node
// transforms applied, triangle lists, strips and fans, indexed or not.
#pragma once
#include <string>
#include <vector>

#include "nkd/geometry/mesh.h"

namespace nkd {

/// A perspective camera of the file (node transform applied); invalid ones are skipped.
struct SceneCamera {
  std::string name;
  Vec3 eye{0.0f}, forward{0.0f, 0.0f, -1.0f}, up{0.0f, 1.0f, 0.0f};
  float yfov = 0.8f;  ///< vertical field of view, radians
};

/// A loaded scene: world-space triangles plus what was dropped on the way.
struct Scene {
  std::string path;
  Mesh mesh;
  MeshReport report;
  size_t mesh_instances = 0;  ///< (node, mesh) pairs visited
  std::vector<SceneCamera> cameras;
};

/// Loads a glTF 2.0 file. Throws InputError naming the file for a missing file, malformed JSON or
/// GLB, missing buffers, required extensions we cannot decode (Draco, meshopt), non-float
/// positions, indices out of range, NaN/Inf vertices, or a scene with no usable triangles.
Scene load_gltf(const std::string& path);

}  // namespace nkd
