// SPDX-License-Identifier: MIT
#include "nkd/io/file.h"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <unistd.h>

#include "nkd/core/error.h"

namespace nkd {

void write_file_atomic(const std::string& path, const std::string& bytes) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw InputError(path, "cannot write: it is a folder");
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw InputError(path, std::string("cannot open for writing (") + std::strerror(errno) + ")");
    f.write(bytes.data(), std::streamsize(bytes.size()));
    f.flush();
    f.close();  // a full disk shows here at the latest
    if (!f) {
      fs::remove(tmp, ec);
      throw InputError(path, "write failed after " + std::to_string(bytes.size()) + " bytes were given (disk full?)");
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    std::error_code ec2;
    fs::remove(tmp, ec2);
    throw InputError(path, "cannot move the written file into place (" + ec.message() + ")");
  }
}

void check_not_an_input(const std::string& output, const std::vector<std::string>& inputs, const std::string& flag) {
  namespace fs = std::filesystem;
  for (const std::string& in : inputs) {
    if (in.empty()) continue;
    std::error_code ec;
    bool same = fs::exists(output, ec) && fs::exists(in, ec) && fs::equivalent(output, in, ec);
    if (!same) same = fs::weakly_canonical(output, ec) == fs::weakly_canonical(in, ec) && !ec;
    if (same) throw InputError(output, flag + " would overwrite the input " + in);
  }
}

}  // namespace nkd
