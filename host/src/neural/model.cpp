// SPDX-License-Identifier: MIT
#include "nkd/neural/model.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>

#include "nkd/core/error.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/json_blob.h"

namespace nkd {

namespace {
constexpr char kMagic[4] = {'N', 'K', 'D', 'M'};  // .nkdm, in a json_blob container
constexpr uint32_t kVersion = 1;
}  // namespace

std::vector<std::vector<double>> init_params(const NeuralConfig& c, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<std::vector<double>> out;
  for (int k = 0; k < c.depth; ++k) {
    std::vector<double> p(c.encoder.parameter_count(), 0.0);
    for (const EncoderLayer& l : encoder_layers(c.encoder)) {
      // He-uniform (limit sqrt(6 / fan_in)) for ReLU layers; the last, linear layer starts small
      // so the first splits sit near the middle of the tight bounds (lambda' = 0.5 + y).
      double lim = l.relu ? std::sqrt(6.0 / l.in) : 0.1 * std::sqrt(6.0 / (l.in + l.out));
      std::uniform_real_distribution<double> u(-lim, lim);
      for (int i = 0; i < l.in * l.out; ++i) p[l.w + size_t(i)] = u(rng);
    }
    out.push_back(std::move(p));
  }
  return out;
}

void save_model(const NeuralModel& m, const std::string& path) {
  nlohmann::json j;
  j["config"] = nlohmann::json::parse(neural_config_to_json(m.config));
  j["task"] = m.task;
  j["metadata"] = nlohmann::json::parse(m.metadata);
  std::vector<const std::vector<double>*> arrays;
  for (const auto& p : m.params) arrays.push_back(&p);
  write_json_blob(path, kMagic, kVersion, j.dump(), arrays);
}

NeuralModel load_model(const std::string& path, const std::string& expect_task) {
  JsonBlob blob = read_json_blob(path, kMagic, kVersion, "model");
  NeuralModel m;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(blob.json);
    m.task = j.at("task").get<std::string>();
    m.metadata = j.value("metadata", nlohmann::json::object()).dump();
  } catch (const std::exception& e) {
    throw InputError(path, std::string("malformed model header: ") + e.what());
  }
  m.config = neural_config_from_json(j["config"].dump(), path);
  if (m.task != "nn" && m.task != "rt") throw InputError(path, "unknown task '" + m.task + "'");
  if (!expect_task.empty() && m.task != expect_task)
    throw InputError(path, "model is for task " + m.task + ", not " + expect_task);
  size_t P = m.config.encoder.parameter_count(), D = size_t(m.config.depth);
  if (blob.data.size() != P * D)
    throw InputError(path, "size mismatch: the config needs " + std::to_string(D) + " x " + std::to_string(P) +
                               " parameters, the file has " + std::to_string(blob.data.size()));
  m.params.assign(D, std::vector<double>(P));
  for (size_t k = 0; k < D; ++k) {
    std::copy(blob.data.begin() + long(k * P), blob.data.begin() + long((k + 1) * P), m.params[k].begin());
    for (size_t i = 0; i < P; ++i)
      if (!std::isfinite(m.params[k][i]))
        throw InputError(path, "non-finite parameter at level " + std::to_string(k) + " index " + std::to_string(i));
  }
  return m;
}

Inference parse_inference(const std::string& s) {
  if (s == "greedy") return Inference::kGreedy;
  if (s == "recursive") return Inference::kRecursive;
  throw InvalidArgument("unknown inference '" + s + "' (expected greedy or recursive)");
}

namespace {

// World-space splits can round onto or past a face of their node box: keep them inside.
void clamp_splits(KdTree& t) {
  auto boxes = t.node_bounds();
  for (size_t i = 0; i < t.nodes.size(); ++i)
    if (!t.nodes[i].is_leaf()) {
      int a = int(t.nodes[i].axis);
      t.nodes[i].split = std::clamp(t.nodes[i].split, boxes[i].lo[a], boxes[i].hi[a]);
    }
}

// Appends the subtree of a greedy descent's node n on level k (NeuralCl::infer_greedy) to t.
void emit_greedy(const std::vector<std::vector<GreedyNode>>& g, const RootTransform& rt, size_t k, int n, KdTree& t) {
  if (k >= g.size() || g[k][size_t(n)].axis < 0) {
    t.nodes.push_back(KdNode());
    return;
  }
  const GreedyNode& gn = g[k][size_t(n)];
  size_t self = t.nodes.size();
  KdNode inner;
  inner.axis = uint32_t(gn.axis);
  inner.split = rt.coord_to_world(gn.axis, float(gn.split));
  t.nodes.push_back(inner);
  emit_greedy(g, rt, k + 1, gn.left, t);
  t.nodes[self].a = uint32_t(t.nodes.size());
  emit_greedy(g, rt, k + 1, gn.right, t);
}

// Appends the subtree of the expanded tree's node n on level k to t: recursive, the option of the
// minimum (first of equals) as the forward chose it; otherwise (greedy, or a shallower tree than
// trained) the axis whose inferred offset has the lowest one-level cost (Eq. 4 with leaf
// children), a leaf when that does not pay and leaves are allowed.
void emit_expanded(const std::vector<LevelArrays>& lv, const NeuralConfig& cfg, bool recursive, int depth,
                   const RootTransform& rt, int k, size_t n, KdTree& t) {
  const LevelArrays& L = lv[size_t(k)];
  int axis = -1;
  if (k < depth && L.count[n] > 0) {
    if (recursive) {
      size_t best = 0;
      for (size_t o = 1; o < 4; ++o)
        if (L.option_cost[n * 4 + o] < L.option_cost[n * 4 + best]) best = o;
      axis = int(best) - 1;
    } else {
      const LevelArrays& C = lv[size_t(k) + 1];
      axis = greedy_axis(cfg, n, L.count[n], &L.box[n * 6], C.box.data(), C.count.data(),
                         cfg.surface_radius > 0 ? &L.surface.at(n * 12) : nullptr);  // level() reads them
    }
  }
  if (axis < 0) {
    t.nodes.push_back(KdNode());
    return;
  }
  size_t self = t.nodes.size();
  KdNode inner;
  inner.axis = uint32_t(axis);
  inner.split = rt.coord_to_world(axis, float(L.split[n * 3 + size_t(axis)]));
  t.nodes.push_back(inner);
  emit_expanded(lv, cfg, recursive, depth, rt, k + 1, child_index(n, axis, 0), t);
  t.nodes[self].a = uint32_t(t.nodes.size());
  emit_expanded(lv, cfg, recursive, depth, rt, k + 1, child_index(n, axis, 1), t);
}

}  // namespace

KdTree infer_top_tree(NeuralCl& net, const std::vector<Vec3>& samples, const Bounds& box, Inference mode, int depth,
                      bool full_forward) {
  const NeuralConfig& cfg = net.config();
  if (depth < 1 || depth > cfg.depth)
    throw InvalidArgument("neural inference: depth " + std::to_string(depth) + " outside [1, " +
                          std::to_string(cfg.depth) + "]");
  if (samples.empty()) throw InvalidArgument("neural inference: no samples");
  // Root space: the samples' box scaled to max extent 1 (paper §2).
  RootTransform rt = RootTransform::fit(box);
  Cloud cloud(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    Vec3 q = rt.to_root(samples[i]);
    cloud[i] = {q.x, q.y, q.z};
  }
  Vec3 lo = rt.to_root(box.lo), hi = rt.to_root(box.hi);
  Box6 root{lo.x, lo.y, lo.z, hi.x, hi.y, hi.z};
  KdTree t;
  t.bounds = box;
  t.kind = PrimKind::kPoints;
  if (mode == Inference::kGreedy && !full_forward) {
    // Greedy descent: only the chosen nodes are encoded.
    emit_greedy(net.infer_greedy(cloud, root, depth), rt, 0, 0, t);
  } else {
    net.forward_inference(cloud, root);
    // The recursive choice reads the inner levels only; the greedy one the children's boxes too.
    const bool recursive = mode == Inference::kRecursive && depth == cfg.depth;
    std::vector<LevelArrays> lv;
    for (int k = 0; k <= depth; ++k) lv.push_back(recursive && k == depth ? LevelArrays() : net.level(k, false));
    emit_expanded(lv, cfg, recursive, depth, rt, 0, 0, t);
  }
  clamp_splits(t);
  // Leaves own nothing yet; populate_points / populate_triangles fill them.
  return t;
}

TopBuilder neural_top_builder(NeuralCl& net, Inference mode, double* ms_infer) {
  return [&net, mode, ms_infer](const std::vector<Vec3>& s, const Bounds& box, const CostModel& cm, int depth) {
    Timer t;
    net.set_leaf_scale(cm.params.leaf.scale);  // the pipeline's N / M
    KdTree tree = infer_top_tree(net, s, box, mode, std::min(depth, net.config().depth));
    if (ms_infer) *ms_infer = t.ms();
    return tree;
  };
}

}  // namespace nkd

namespace nkd {

std::string bundled_model_path(const std::string& task) {
#ifndef NKD_SOURCE_DIR
#define NKD_SOURCE_DIR "."
#endif
#ifndef NKD_DATA_DIR
#define NKD_DATA_DIR "/usr/local/share/nkd"
#endif
  const std::string name = task == "rt" ? "rt_sah_d4.nkdm" : "nn_vvh_d5.nkdm";
  std::vector<std::string> dirs;
  if (const char* d = std::getenv("NKD_MODEL_DIR")) dirs.push_back(d);
  dirs.push_back("./models");
  // An installed program's own share/nkd, wherever the prefix was moved to.
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) dirs.push_back((exe.parent_path().parent_path() / "share" / "nkd" / "models").string());
  for (const char* d : {NKD_SOURCE_DIR "/models", NKD_DATA_DIR "/models"}) dirs.push_back(d);
  for (const std::string& d : dirs) {
    std::ifstream f(d + "/" + name);
    if (f) return d + "/" + name;
  }
  return "models/" + name;
}

}  // namespace nkd
