// SPDX-License-Identifier: MIT
// The neural top-tree builder as the command line sets it up (nkd build, query): the flags
// --model, --inference and --device read into the library's make_neural_top (nkd/nkd.h).
#pragma once
#include <cstdio>
#include <memory>
#include <string>

#include "args.h"
#include "nkd/nkd.h"

namespace nkd::cli {

/// The Inference of --inference (a UsageError for another word).
inline Inference inference_flag(const Args& args) {
  try {
    return parse_inference(args.str("inference", kDefaultInference));
  } catch (const InvalidArgument& e) {
    throw UsageError(e.what());
  }
}

/// Reads --model and --inference; the policy picks the depth for `primitives` unless
/// `depth_override` >= 0. Prints the choice unless `quiet`. The model runs on `device` (--device).
inline std::unique_ptr<NeuralTop> make_neural_top(const Args& args, Device& device, Task task, CostKind cost,
                                                  size_t primitives, int depth_override, bool quiet) {
  auto nt = nkd::make_neural_top(device, task, cost, args.str("model", ""), inference_flag(args), primitives,
                                 depth_override);
  if (!quiet) std::printf("neural top        %s: %s\n", nt->choice.neural ? "yes" : "no", nt->choice.reason.c_str());
  return nt;
}

}  // namespace nkd::cli
