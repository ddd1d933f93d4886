// SPDX-License-Identifier: MIT
// nkd_app: the neural top-tree builder as the command line sets it up (nkd build, query, render):
// the flags --model and --inference read into the library's make_neural_top (nkd/nkd.h).
#pragma once
#include <memory>
#include <string>

#include "nkd/app/args.h"
#include "nkd/nkd.h"

namespace nkd::cli {

/// The Inference of --inference (a UsageError for another word).
Inference inference_flag(const Args& args);

/// Reads --model and --inference; the policy picks the depth for `primitives` unless
/// `depth_override` >= 0. Prints the choice unless `quiet`. The model runs on `device`.
std::unique_ptr<NeuralTop> make_neural_top(const Args& args, Device& device, Task task, CostKind cost,
                                           size_t primitives, int depth_override, bool quiet);

}  // namespace nkd::cli
