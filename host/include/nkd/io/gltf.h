// SPDX-License-Identifier: MIT
// glTF 2.0 scenes (.gltf and .glb) through tinygltf: every mesh of the default scene with node
// transforms applied, triangle lists, strips and fans, indexed or not.
#pragma once
#include <string>

#include "nkd/geometry/mesh.h"

namespace nkd {

/// A loaded scene: world-space triangles plus what was dropped on the way.
struct Scene {
  std::string path;
  Mesh mesh;
  MeshReport report;
  size_t mesh_instances = 0;  ///< (node, mesh) pairs visited
};

/// Loads a glTF 2.0 file. Throws InputError naming the file for a missing file, malformed JSON or
/// GLB, missing buffers, required extensions we cannot decode (Draco, meshopt), non-float
/// positions, indices out of range, NaN/Inf vertices, or a scene with no usable triangles.
Scene load_gltf(const std::string& path);

}  // namespace nkd
