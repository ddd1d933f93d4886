// SPDX-License-Identifier: MIT
// What the fuzz targets share: the readers take paths, so each input is written to one file per
// process (in $TMPDIR, replaced in place), and every nkd::Error is an expected outcome. Anything
// else (a crash, a sanitizer report, another exception type, a hang) is a finding.
#pragma once
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "nkd/core/error.h"

namespace nkd::fuzz {

inline const std::string& input_path(const char* ext) {
  static const std::string path = [&] {
    const char* dir = std::getenv("TMPDIR");
    return std::string(dir && *dir ? dir : "/tmp") + "/nkd_fuzz_" + std::to_string(::getpid()) + ext;
  }();
  return path;
}

inline const std::string& write_input(const uint8_t* data, size_t size, const char* ext) {
  const std::string& path = input_path(ext);
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  return path;
}

/// Runs `read` on the input; nkd's own errors are the expected way to refuse it.
template <class Read>
int run(const uint8_t* data, size_t size, const char* ext, Read&& read) {
  const std::string& path = write_input(data, size, ext);
  try {
    read(path);
  } catch (const nkd::Error&) {
  }
  return 0;
}

}  // namespace nkd::fuzz
