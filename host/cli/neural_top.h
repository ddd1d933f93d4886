// SPDX-License-Identifier: MIT
// The neural top-tree builder as the command line sets it up (nkd build, render, trace): the
// model file, the depth policy's choice and its reason, and the OpenCL device it runs on.
#pragma once
#include <cstdio>
#include <fstream>
#include <future>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "args.h"
#include "nkd/cl/context.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/model.h"
#include "nkd/neural/policy.h"

namespace nkd::cli {

/// The shipped model of the task (neural/model.h bundled_model_path).
inline std::string default_model_path(Task task) { return bundled_model_path(to_string(task)); }

struct NeuralTop {
  std::unique_ptr<cl::Context> ctx;
  std::unique_ptr<NeuralCl> net;
  TopBuilder top;        ///< the neural builder, or the greedy one when the policy says no
  NeuralChoice choice;
  nlohmann::json info;   ///< model, inference, used, depth, reason, device, ms_program_build
  double ms_infer = 0;   ///< written by every call of `top`
};

/// Starts creating the OpenCL context of --device on another thread, to overlap the runtime's
/// start-up (about 20 ms for PoCL) with loading the scene or the points.
inline std::future<std::unique_ptr<cl::Context>> start_context(const Args& args) {
  std::string selector = args.str("device", "");
  return std::async(std::launch::async, [selector] { return std::make_unique<cl::Context>(selector); });
}

/// Reads --model, --inference, --device from `args`; the policy picks the depth for `primitives`
/// unless `depth_override` >= 0. Prints the choice unless `quiet`. `pending`: a context started
/// by start_context (its errors surface here).
inline std::unique_ptr<NeuralTop> make_neural_top(const Args& args, Task task, CostKind cost, size_t primitives,
                                                  int depth_override, bool quiet,
                                                  std::future<std::unique_ptr<cl::Context>>* pending = nullptr) {
  auto nt = std::make_unique<NeuralTop>();
  std::string path = args.str("model", default_model_path(task));
  Inference mode;
  try {
    mode = parse_inference(args.str("inference", kDefaultInference));
  } catch (const InvalidArgument& e) {
    throw UsageError(e.what());
  }
  NeuralModel model = load_model(path, to_string(task));
  if (model.config.cost.kind != cost)
    throw InputError(path, std::string("model trained for ") + to_string(model.config.cost.kind) + ", build asks " +
                               to_string(cost));
  nt->choice = choose_neural(task, primitives, model.config.depth, depth_override);
  nt->info = {{"model", path}, {"inference", args.str("inference", kDefaultInference)}, {"used", nt->choice.neural},
              {"depth", nt->choice.depth}, {"reason", nt->choice.reason}};
  if (!quiet) std::printf("neural top        %s: %s\n", nt->choice.neural ? "yes" : "no", nt->choice.reason.c_str());
  if (nt->choice.neural) {
    nt->ctx = pending && pending->valid() ? pending->get() : std::make_unique<cl::Context>(args.str("device", ""));
    nt->net = std::make_unique<NeuralCl>(*nt->ctx, model.config, false, NeuralCl::Programs::kInference);
    nt->net->set_params(model.params);
    nt->top = neural_top_builder(*nt->net, mode, &nt->ms_infer);
    nt->info["device"] = nt->ctx->info().name;
    nt->info["ms_program_build"] = nt->net->ms_setup;
  } else {
    nt->top = top_builder(make_request(task, "greedy"));
  }
  return nt;
}

}  // namespace nkd::cli
