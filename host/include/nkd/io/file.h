// SPDX-License-Identifier: MIT
// Writing result files safely: through a temporary file and a rename (a reader never sees a torn
// file, a failed write leaves none), every failure an InputError naming the path; and the check
// that an output does not name one of the command's inputs.
#pragma once
#include <string>
#include <vector>

namespace nkd {

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed and closed,
/// then renamed over `path`. A full disk, an unwritable folder or a failed rename is an
/// InputError(path) and removes the temporary.
void write_file_atomic(const std::string& path, const std::string& bytes);

/// Throws InputError(output) when `output` is the same file as any of `inputs` (by identity when
/// both exist, else by normalised path), naming the flag that gave it.
void check_not_an_input(const std::string& output, const std::vector<std::string>& inputs, const std::string& flag);

}  // namespace nkd
