// SPDX-License-Identifier: MIT
// Trained models (.nkdm) and inference of a top tree (paper §4.3): the encoders run over the
// expanded tree of a cloud on the OpenCL device; recursive inference follows the minimum of Eq. 4
// from the root, greedy inference picks each node's axis by the one-level cost of its (already
// inferred) offsets. Either gives the shared k-d tree layout with unexpanded leaves.
//
// .nkdm, little-endian: "NKDM", u32 version (1), u32 json length, the JSON (config, task,
// metadata), then depth x parameter_count float64 values. Loading rejects truncation, other
// versions, malformed JSON, a parameter count that does not match the config, and NaN/Inf values.
#pragma once
#include <string>
#include <vector>

#include "nkd/kdtree/kdtree.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/config.h"
#include "nkd/neural/neural_cl.h"

namespace nkd {

struct NeuralModel {
  NeuralConfig config;
  std::string task = "nn";                  ///< nn (VVH) or rt (SAH)
  std::string metadata = "{}";              ///< JSON: training command, scenes, steps, ...
  std::vector<std::vector<double>> params;  ///< [depth][parameter_count]
};

/// He-uniform weights for the ReLU layers, a small uniform last layer, zero biases (paper §6).
std::vector<std::vector<double>> init_params(const NeuralConfig& c, uint64_t seed);

void save_model(const NeuralModel& m, const std::string& path);
/// Throws InputError naming the file and the problem. `expect_task` ("" = any) must match.
NeuralModel load_model(const std::string& path, const std::string& expect_task = "");

/// The shipped model of a task ("nn": nn_vvh_d5.nkdm, "rt": rt_sah_d4.nkdm), from the first of
/// $NKD_MODEL_DIR, ./models, the running program's ../share/nkd/models, the source tree's
/// models/ and the configured install prefix's share/nkd/models that holds it (the bare relative path when none does,
/// so the error names it).
std::string bundled_model_path(const std::string& task);

enum class Inference { kGreedy, kRecursive };
Inference parse_inference(const std::string& s);
/// The default of nkd and the benches: recursive, since the shipped models are trained on the
/// recursive cost and their recursively inferred tops give cheaper final trees than greedy
/// inference (docs/results/neural_nn.md, neural_rt.md), in more time (BM_NeuralInference in
/// bench/bench_build.cpp; a process's first call takes longer).
constexpr const char* kDefaultInference = "recursive";

/// Top tree over `samples` (world space) in `box`, depth <= the model's depth. Greedy inference
/// encodes only the chosen nodes; full_forward = true runs it on the whole expanded tree instead
/// (the slow twin, for tests). Recursive inference always needs the whole expanded tree.
KdTree infer_top_tree(NeuralCl& net, const std::vector<Vec3>& samples, const Bounds& box, Inference mode, int depth,
                      bool full_forward = false);

/// A TopBuilder (pipeline.h) running `net`; `ms_infer` receives the inference time of each call.
TopBuilder neural_top_builder(NeuralCl& net, Inference mode, double* ms_infer = nullptr);

}  // namespace nkd
