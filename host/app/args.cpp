// SPDX-License-Identifier: MIT
#include "nkd/app/args.h"

#include <cstdio>
#include <cstdlib>

#include "nkd/app/neural_flags.h"
#include "nkd/neural/policy.h"

namespace nkd::cli {

Args::Args(int argc, char** argv, int first, const std::set<std::string>& flags, const std::set<std::string>& options) {
  for (int i = first; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) != 0) {
      positional_.push_back(a);
      continue;
    }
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
  }
}

std::string Args::str(const std::string& k, const std::string& def) const {
  auto it = values_.find(k);
  return it == values_.end() ? def : it->second;
}

long long Args::integer(const std::string& k, long long def, long long lo, long long hi) const {
  auto it = values_.find(k);
  if (it == values_.end()) return def;
  char* end = nullptr;
  long long v = std::strtoll(it->second.c_str(), &end, 10);
  if (it->second.empty() || *end != '\0') throw UsageError("--" + k + ": not an integer: '" + it->second + "'");
  if (v < lo || v > hi)
    throw UsageError("--" + k + ": " + it->second + " outside [" + std::to_string(lo) + ", " + std::to_string(hi) +
                     "]");
  return v;
}

double Args::real(const std::string& k, double def, double lo, double hi) const {
  auto it = values_.find(k);
  if (it == values_.end()) return def;
  char* end = nullptr;
  double v = std::strtod(it->second.c_str(), &end);
  if (it->second.empty() || *end != '\0' || !(v >= lo && v <= hi))
    throw UsageError("--" + k + ": bad value '" + it->second + "' (expected a number in [" + std::to_string(lo) + ", " +
                     std::to_string(hi) + "])");
  return v;
}

void print_conversion(const std::string& path, const std::string& conversion) {
  if (!conversion.empty()) std::fprintf(stderr, "nkd: note: %s: %s\n", path.c_str(), conversion.c_str());
}

Builder builder_flag(const Args& args, const std::string& command, Builder def, const std::vector<Builder>& allowed) {
  if (!args.has("builder")) return def;
  try {
    return parse_builder(args.str("builder", ""), allowed);
  } catch (const InvalidArgument& e) {
    throw UsageError(command + ": --builder: " + e.what());
  }
}

SplitSearch parse_split_search(const std::string& s) {
  try {
    return parse_split_search_name(s);
  } catch (const InvalidArgument& e) {
    throw UsageError(std::string("--expansion: ") + e.what());
  }
}

long long check_flag(const Args& args) {
  if (args.has("check") && args.has("verify")) throw UsageError("--check and --verify (its old name) given together");
  const char* key = args.has("verify") ? "verify" : "check";
  if (!args.has(key)) return -1;
  if (args.str(key, "") == "all") return kCheckEveryPoint;
  try {
    return args.integer(key, 0, 0, 1ll << 31);
  } catch (const UsageError& e) {
    throw UsageError(std::string(e.what()) + " (a point count, 0 for off, or 'all')");
  }
}

CheckPricing check_pricing_flag(const Args& args, CheckPricing fallback) {
  try {
    return parse_check_pricing(args.str("check-pricing", to_string(fallback)));
  } catch (const InvalidArgument& e) {
    throw UsageError(std::string("--check-pricing: ") + e.what());
  }
}

std::string with_npy(const std::string& p) {
  return p.size() >= 4 && p.compare(p.size() - 4, 4, ".npy") == 0 ? p : p + ".npy";
}

Inference inference_flag(const Args& args) {
  try {
    return parse_inference(args.str("inference", kDefaultInference));
  } catch (const InvalidArgument& e) {
    throw UsageError(e.what());
  }
}

std::unique_ptr<NeuralTop> make_neural_top(const Args& args, Device& device, Task task, CostKind cost,
                                           size_t primitives, int depth_override, bool quiet) {
  auto nt =
      nkd::make_neural_top(device, task, cost, args.str("model", ""), inference_flag(args), primitives, depth_override);
  if (!quiet) std::printf("neural top        %s: %s\n", nt->choice.neural ? "yes" : "no", nt->choice.reason.c_str());
  return nt;
}

}  // namespace nkd::cli
