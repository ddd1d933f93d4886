// SPDX-License-Identifier: MIT
// Where the shared test scenes live: $NKD_SCENES, else ../shared/scenes above the working
// directory or the source tree. Used by tests, benches and result scripts alike.
#pragma once
#include <string>
#include <vector>

namespace nkd {

/// Folder holding MANIFEST.tsv and the .glb scenes, or "" when none is found.
std::string shared_scenes_dir();

/// One MANIFEST.tsv row: file name and triangle count.
struct SceneEntry {
  std::string file;
  std::string path;  ///< dir + "/" + file
  size_t triangles = 0;
};

/// Rows of dir/MANIFEST.tsv in file order. Throws InputError when it is missing or malformed.
std::vector<SceneEntry> read_scene_manifest(const std::string& dir);

}  // namespace nkd
