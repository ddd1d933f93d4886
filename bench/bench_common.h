// SPDX-License-Identifier: MIT
// What the plain-runner benches (nkd_bench_nn, nkd_bench_rt) share: the scenes to run (--scene
// filters the manifest), the optional neural top from --model, and the median.
#pragma once
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "nkd/app/args.h"
#include "nkd/cl/context.h"
#include "nkd/core/error.h"
#include "nkd/core/timer.h"
#include "nkd/io/scenes.h"
#include "nkd/neural/model.h"

namespace nkd::bench {

/// The median (the mean of the middle two for an even count).
inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

/// Times every function once per round, starting each round one function further on, so that the
/// drift of a shared machine falls on all of them alike: ms[function][round]. With `warm`, each
/// timed call follows an untimed call of the same function, so every timing starts from that
/// function's own cache state (without it, a call that follows the other tree's runs colder; with
/// two functions the rotation would run one of them twice in a row every other round).
inline std::vector<std::vector<double>> time_interleaved(int rounds, const std::vector<std::function<void(int)>>& fns,
                                                         bool warm = false) {
  std::vector<std::vector<double>> ms(fns.size(), std::vector<double>(size_t(std::max(rounds, 0))));
  for (int r = 0; r < rounds; ++r)
    for (size_t k = 0; k < fns.size(); ++k) {
      size_t f = (k + size_t(r)) % fns.size();
      if (warm) fns[f](r);
      Timer t;
      fns[f](r);
      ms[f][size_t(r)] = t.ms();
    }
  return ms;
}

/// Median over rounds of a[r] / b[r]: a ratio taken within each round, then the median.
inline double median_ratio(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> q;
  for (size_t r = 0; r < std::min(a.size(), b.size()); ++r) q.push_back(a[r] / b[r]);
  return median(q);
}

/// The manifest's scenes of `dir`, or only --scene FILE (an InvalidArgument if it is not listed).
inline std::vector<SceneEntry> selected_scenes(const cli::Args& args, const std::string& dir) {
  std::vector<SceneEntry> scenes = read_scene_manifest(dir);
  if (args.has("scene")) {
    std::string only = args.str("scene", "");
    scenes.erase(std::remove_if(scenes.begin(), scenes.end(), [&](const SceneEntry& e) { return e.file != only; }),
                 scenes.end());
    if (scenes.empty()) throw InvalidArgument("--scene " + only + ": not in " + dir + "/MANIFEST.tsv");
  }
  return scenes;
}

/// --points / --queries of the nearest-neighbour benches: N surface samples (default 1M) and Q
/// surface queries per batch (default 100K).
struct NnSizes {
  size_t points = 0, queries = 0;
};
inline NnSizes nn_sizes(const cli::Args& args) {
  return {size_t(args.integer("points", 1000000, 1000, 1 << 26)),
          size_t(args.integer("queries", 100000, 100, 1 << 24))};
}

/// The neural top builder of --model for `task` (--inference, recursive by default as in nkd), or
/// an empty builder.
struct NeuralBench {
  std::unique_ptr<NeuralCl> net;
  TopBuilder top;
  double ms_infer = 0;  ///< written by every call of `top`
  int depth = 0;        ///< the model's depth
  std::string inference;
};
/// The model of the flag `flag` (default --model), none (top empty) without it.
inline std::unique_ptr<NeuralBench> neural_from_args(const cli::Args& args, const std::string& task,
                                                     const char* flag = "model") {
  auto nb = std::make_unique<NeuralBench>();
  if (!args.has(flag)) return nb;
  NeuralModel m = load_model(args.str(flag, ""), task);
  nb->net = std::make_unique<NeuralCl>(cl::Context::shared(), m.config, false, NeuralCl::Programs::kInference);
  nb->net->set_params(m.params);
  nb->inference = args.str("inference", kDefaultInference);
  nb->top = neural_top_builder(*nb->net, parse_inference(nb->inference), &nb->ms_infer);
  nb->depth = m.config.depth;
  return nb;
}

/// Writes `out` to the --json file (an InputError naming it when it cannot be written), or to stdout.
inline void write_json(const cli::Args& args, const nlohmann::json& out) {
  std::string text = out.dump(1);
  if (!args.has("json")) {
    std::puts(text.c_str());
    return;
  }
  const std::string path = args.str("json", "");
  std::ofstream f(path);
  if (!(f << text << "\n")) throw InputError(path, "cannot write the results");
}

/// A bench's main: bad flags exit 2, any other error 1, each reported with the bench's name.
template <class Body>
int run_main(const char* name, Body&& body) {
  try {
    return body();
  } catch (const cli::UsageError& e) {
    std::fprintf(stderr, "%s: error: %s\n", name, e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", name, e.what());
    return 1;
  }
}

}  // namespace nkd::bench
