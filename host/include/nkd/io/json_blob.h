// SPDX-License-Identifier: MIT
// The container shared by .nkdm models and .nkdc checkpoints (docs/FORMATS.md): 4-byte magic,
// u32 version, u32 JSON length, the JSON text, then float64 values, little-endian.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace nkd {

/// Writes the file through a temporary and a rename, so a crash never leaves a torn file.
void write_json_blob(const std::string& path, const char (&magic)[4], uint32_t version, const std::string& json,
                     const std::vector<const std::vector<double>*>& arrays);

struct JsonBlob {
  std::string json;
  std::vector<double> data;
};

/// Reads one. `what` names the kind in errors ("model", "checkpoint"); InputError for a missing
/// file, bad magic, another version, a truncated header or data that is not whole float64 values.
JsonBlob read_json_blob(const std::string& path, const char (&magic)[4], uint32_t version, const std::string& what);

}  // namespace nkd
