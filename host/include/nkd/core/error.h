// SPDX-License-Identifier: MIT
// The project's error types: every library failure is one of these, all deriving from nkd::Error.
// Messages follow "where: what (detail)" and quote the offending value.
#pragma once
#include <sstream>
#include <stdexcept>
#include <string>

namespace nkd {

/// Base of every error the library throws.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Bad input data: names the file (or "<memory>") and what was wrong in it.
class InputError : public Error {
 public:
  InputError(const std::string& path, const std::string& what) : Error(path + ": " + what), path_(path) {}
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

/// API misuse: wrong shapes, negative depth, unknown option values.
class InvalidArgument : public Error {
 public:
  using Error::Error;
};

/// An internal invariant failed: a bug, never bad input.
class InternalError : public Error {
 public:
  using Error::Error;
};

namespace detail {
/// Collects the context streamed after NKD_CHECK and throws when destroyed.
class CheckFailure {
 public:
  CheckFailure(const char* cond, const char* file, int line) {
    os_ << file << ":" << line << ": check failed: " << cond << " ";
  }
  template <class T>
  CheckFailure& operator<<(const T& v) {
    os_ << v;
    return *this;
  }
  [[noreturn]] ~CheckFailure() noexcept(false) { throw InternalError(os_.str()); }

 private:
  std::ostringstream os_;
};
}  // namespace detail

}  // namespace nkd

/// Always-on invariant check; stream context after it: NKD_CHECK(a < b) << "a=" << a;
#define NKD_CHECK(cond) \
  if (cond) {           \
  } else                \
    ::nkd::detail::CheckFailure(#cond, __FILE__, __LINE__)
