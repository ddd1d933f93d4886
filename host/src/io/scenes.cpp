// SPDX-License-Identifier: MIT
#include "nkd/io/scenes.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "nkd/core/error.h"

#ifndef NKD_SOURCE_DIR
#define NKD_SOURCE_DIR "."
#endif

namespace nkd {

std::string shared_scenes_dir() {
  if (const char* e = std::getenv("NKD_SCENES")) return e;
  for (const char* c :
       {"../shared/scenes", "../../shared/scenes", "../../../shared/scenes", NKD_SOURCE_DIR "/../shared/scenes"})
    if (std::filesystem::exists(std::string(c) + "/MANIFEST.tsv")) return c;
  return "";
}

std::vector<SceneEntry> read_scene_manifest(const std::string& dir) {
  std::string path = dir + "/MANIFEST.tsv";
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open the scene manifest");
  std::vector<SceneEntry> out;
  std::string line;
  size_t line_no = 0;
  while (std::getline(in, line)) {
    if (++line_no == 1 || line.empty()) continue;  // header
    std::vector<std::string> cols;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, '\t');) cols.push_back(c);
    if (cols.size() < 4) throw InputError(path, "line " + std::to_string(line_no) + ": fewer than 4 columns");
    SceneEntry e;
    e.file = cols[0];
    e.path = dir + "/" + cols[0];
    try {
      e.triangles = size_t(std::stoull(cols[3]));
    } catch (const std::exception&) {
      throw InputError(path, "line " + std::to_string(line_no) + ": triangle count '" + cols[3] + "' is not a number");
    }
    out.push_back(e);
  }
  return out;
}

}  // namespace nkd
