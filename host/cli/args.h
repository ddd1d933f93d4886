// SPDX-License-Identifier: MIT
// A small command-line parser shared by nkd and nkd-train: positionals, --key value, --flag.
// Every malformed value or unknown option is a UsageError (exit code 2).
#pragma once
#include <cstdio>
#include <cstdlib>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "nkd/core/error.h"
#include "nkd/kdtree/build_greedy.h"

namespace nkd::cli {

class UsageError : public Error {
 public:
  using Error::Error;
};

class Args {
 public:
  /// `flags` take no value; `options` take one.
  Args(int argc, char** argv, int first, const std::set<std::string>& flags, const std::set<std::string>& options) {
    for (int i = first; i < argc; ++i) {
      std::string a = argv[i];
      if (a.rfind("--", 0) == 0) {
        std::string key = a.substr(2), val;
        size_t eq = key.find('=');
        bool has_eq = eq != std::string::npos;
        if (has_eq) val = key.substr(eq + 1), key = key.substr(0, eq);
        if (flags.count(key)) {
          if (has_eq) throw UsageError("option --" + key + " takes no value");
          flags_.insert(key);
        } else if (options.count(key)) {
          if (!has_eq) {
            if (i + 1 >= argc) throw UsageError("option --" + key + " needs a value");
            val = argv[++i];
          }
          values_[key] = val;
        } else {
          throw UsageError("unknown option --" + key);
        }
      } else {
        positional_.push_back(a);
      }
    }
  }
  bool flag(const std::string& k) const { return flags_.count(k) > 0; }
  bool has(const std::string& k) const { return values_.count(k) > 0; }
  std::string str(const std::string& k, const std::string& def) const {
    auto it = values_.find(k);
    return it == values_.end() ? def : it->second;
  }
  long long integer(const std::string& k, long long def, long long lo, long long hi) const {
    auto it = values_.find(k);
    if (it == values_.end()) return def;
    char* end = nullptr;
    long long v = std::strtoll(it->second.c_str(), &end, 10);
    if (it->second.empty() || *end != '\0') throw UsageError("--" + k + ": not an integer: '" + it->second + "'");
    if (v < lo || v > hi)
      throw UsageError("--" + k + ": " + it->second + " outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return v;
  }
  double real(const std::string& k, double def, double lo, double hi) const {
    auto it = values_.find(k);
    if (it == values_.end()) return def;
    char* end = nullptr;
    double v = std::strtod(it->second.c_str(), &end);
    if (it->second.empty() || *end != '\0' || !(v >= lo && v <= hi))
      throw UsageError("--" + k + ": bad value '" + it->second + "' (expected a number in [" + std::to_string(lo) +
                       ", " + std::to_string(hi) + "])");
    return v;
  }
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::set<std::string> flags_;
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
};

/// Says on stderr what a reader converted (float64, Fortran order), if anything.
inline void print_conversion(const std::string& path, const std::string& conversion) {
  if (!conversion.empty()) std::fprintf(stderr, "nkd: note: %s: %s\n", path.c_str(), conversion.c_str());
}

/// --expansion: fast | exact | binned (build_greedy.h SplitSearch).
inline SplitSearch parse_split_search(const std::string& s) {
  if (s == "fast") return SplitSearch::kFast;
  if (s == "exact") return SplitSearch::kExact;
  if (s == "binned") return SplitSearch::kBinned;
  throw UsageError("--expansion: unknown split search '" + s + "' (expected fast, exact or binned)");
}

}  // namespace nkd::cli
