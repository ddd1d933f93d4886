// SPDX-License-Identifier: MIT
// nkd_app: the command-line helpers shared by nkd, nkd-train and the bench binaries (not part of
// the installed library): a small parser (positionals, --key value, --flag) in which every
// malformed value or unknown option is a UsageError (exit code 2), and the flags' common readers.
#pragma once
#include <map>
#include <set>
#include <string>
#include <vector>

#include "nkd/core/error.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/pipeline.h"

namespace nkd::cli {

class UsageError : public Error {
 public:
  using Error::Error;
};

class Args {
 public:
  /// Parses argv[first..argc): positionals, `--key value` or `--key=value` for `options`, `--flag`
  /// for `flags`. Unknown options, a value given to a flag and a missing value are UsageErrors.
  Args(int argc, char** argv, int first, const std::set<std::string>& flags, const std::set<std::string>& options);
  bool flag(const std::string& k) const { return flags_.count(k) > 0; }
  bool has(const std::string& k) const { return values_.count(k) > 0; }
  std::string str(const std::string& k, const std::string& def) const;
  /// The integer value of --k in [lo, hi], or def when absent; anything else is a UsageError.
  long long integer(const std::string& k, long long def, long long lo, long long hi) const;
  /// The real value of --k in [lo, hi] (NaN refused), or def when absent.
  double real(const std::string& k, double def, double lo, double hi) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::set<std::string> flags_;
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
};

/// Says on stderr what a reader converted (float64, Fortran order), if anything.
void print_conversion(const std::string& path, const std::string& conversion);

/// --builder among `allowed` (def when absent); a UsageError naming `command` and the accepted
/// builders otherwise.
Builder builder_flag(const Args& args, const std::string& command, Builder def, const std::vector<Builder>& allowed);

/// --expansion: fast | exact | binned (build_greedy.h SplitSearch).
SplitSearch parse_split_search(const std::string& s);

/// --check N (the nn top check's point count; --verify, its old name, is read too): N, or -1 when
/// neither is given. Both at once is a UsageError.
long long check_flag(const Args& args);

/// --check-pricing sample|expansion (BuildRequest::check_pricing); `fallback` (the task's request's
/// default) when not given, a UsageError naming the flag for any other name.
CheckPricing check_pricing_flag(const Args& args, CheckPricing fallback = BuildRequest{}.check_pricing);

/// An output path as numpy's save takes it: a name without .npy gets the extension.
std::string with_npy(const std::string& path);

}  // namespace nkd::cli
