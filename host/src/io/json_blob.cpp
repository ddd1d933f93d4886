// SPDX-License-Identifier: MIT
#include "nkd/io/json_blob.h"

#include <cstdio>
#include <cstring>
#include <fstream>

#include "nkd/core/error.h"
#include "nkd/io/file.h"

namespace nkd {

void write_json_blob(const std::string& path, const char (&magic)[4], uint32_t version, const std::string& json,
                     const std::vector<const std::vector<double>*>& arrays) {
  uint32_t len = uint32_t(json.size());
  std::string out(magic, 4);
  out.append(reinterpret_cast<const char*>(&version), 4);
  out.append(reinterpret_cast<const char*>(&len), 4);
  out += json;
  for (const std::vector<double>* a : arrays) out.append(reinterpret_cast<const char*>(a->data()), a->size() * 8);
  write_file_atomic(path, out);
}

JsonBlob read_json_blob(const std::string& path, const char (&magic)[4], uint32_t version, const std::string& what) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw InputError(path, "cannot open " + what + " file");
  uint64_t size = uint64_t(f.tellg());
  f.seekg(0);
  char m[4];
  uint32_t v = 0, len = 0;
  if (size < 12 || !f.read(m, 4) || std::memcmp(m, magic, 4) != 0)
    throw InputError(path, "not an nkd " + what + " (bad magic)");
  f.read(reinterpret_cast<char*>(&v), 4);
  f.read(reinterpret_cast<char*>(&len), 4);
  if (v != version)
    throw InputError(
        path, what + " version " + std::to_string(v) + " not supported (expected " + std::to_string(version) + ")");
  if (12 + uint64_t(len) > size) throw InputError(path, "truncated " + what + " header");
  JsonBlob b;
  b.json.resize(len);
  f.read(b.json.data(), len);
  uint64_t rest = size - 12 - len;
  if (rest % 8)
    throw InputError(path, "size mismatch: " + std::to_string(rest) + " data bytes are not whole float64 values");
  b.data.resize(rest / 8);
  f.read(reinterpret_cast<char*>(b.data.data()), std::streamsize(rest));
  if (!f) throw InputError(path, "read failed");
  return b;
}

}  // namespace nkd
