// SPDX-License-Identifier: MIT
#include "train_loop.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "nkd/core/error.h"
#include "nkd/core/rng.h"
#include "nkd/core/timer.h"
#include "nkd/io/json_blob.h"
#include "nkd/io/json_int.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/build_svh.h"
#include "nkd/neural/model.h"

namespace nkd::train {

namespace {
constexpr char kMagic[4] = {'N', 'K', 'D', 'C'};
constexpr uint32_t kVersion = 1;

std::string fmt_time(double s) {
  char b[32];
  int m = int(s / 60);
  std::snprintf(b, sizeof b, "%dm%02ds", m, int(s - 60 * m));
  return b;
}

// The batch of a step: an epoch-seeded permutation of the training clouds, so any step's batch is
// known without replaying the run (this is what makes --resume exact).
std::vector<size_t> batch_of(int step, size_t n, size_t B, uint64_t seed) {
  size_t per_epoch = std::max<size_t>(1, n / B);
  size_t epoch = size_t(step) / per_epoch, k = size_t(step) % per_epoch;
  Rng rng = Rng(seed).fork(epoch);
  std::vector<size_t> perm(n);
  for (size_t i = 0; i < n; ++i) perm[i] = i;
  for (size_t i = n; i > 1; --i) std::swap(perm[i - 1], perm[rng.below(i)]);
  return std::vector<size_t>(perm.begin() + long(k * B), perm.begin() + long(std::min(n, (k + 1) * B)));
}
}  // namespace

void save_checkpoint(const Checkpoint& c, const std::string& path) {
  nlohmann::json j = {{"step", c.step},
                      {"seed", c.seed},
                      {"config", c.config_json},
                      {"loss", c.loss},
                      {"levels", c.params.size()},
                      {"parameters", c.params.empty() ? 0 : c.params[0].size()}};
  std::vector<const std::vector<double>*> arrays;
  for (const auto* group : {&c.params, &c.m, &c.v})
    for (const auto& v : *group) arrays.push_back(&v);
  if (!c.data_key.empty()) j["data"] = c.data_key;
  if (!c.best_params.empty()) {  // early stopping's state: a fourth group of arrays
    j["best"] = {{"step", c.best_step}, {"since", c.since_best}, {"val", c.best_val}};
    for (const auto& v : c.best_params) arrays.push_back(&v);
  }
  write_json_blob(path, kMagic, kVersion, j.dump(), arrays);
}

Checkpoint load_checkpoint(const std::string& path) {
  JsonBlob blob = read_json_blob(path, kMagic, kVersion, "checkpoint");
  Checkpoint c;
  size_t levels = 0, P = 0;
  bool best = false;
  try {
    auto j = nlohmann::json::parse(blob.json);
    c.step = json_int_value<decltype(c.step)>(j.at("step"), "step");
    c.seed = json_int_value<decltype(c.seed)>(j.at("seed"), "seed");
    c.config_json = j.at("config");
    c.loss = j.at("loss").get<std::vector<double>>();
    levels = json_int_value<size_t>(j.at("levels"), "levels");
    P = json_int_value<size_t>(j.at("parameters"), "parameters");
    c.data_key = j.value("data", "");
    if (j.contains("best")) {
      best = true;
      c.best_step = json_int_value<decltype(c.best_step)>(j["best"].at("step"), "best.step");
      c.since_best = json_int_value<decltype(c.since_best)>(j["best"].at("since"), "best.since");
      c.best_val = j["best"].at("val");
    }
  } catch (const std::exception& e) {
    throw InputError(path, std::string("malformed checkpoint header: ") + e.what());
  }
  const size_t groups = best ? 4 : 3;
  if (levels > blob.data.size() || (levels && P > blob.data.size() / levels) || blob.data.size() != groups * levels * P)
    throw InputError(path, "checkpoint size does not match its header");
  size_t at = 0;
  std::vector<std::vector<std::vector<double>>*> targets = {&c.params, &c.m, &c.v};
  if (best) targets.push_back(&c.best_params);
  for (auto* a : targets) {
    a->assign(levels, std::vector<double>(P));
    for (auto& v : *a) {
      std::copy(blob.data.begin() + long(at), blob.data.begin() + long(at + P), v.begin());
      at += P;
    }
  }
  for (const auto* a : targets)
    for (const auto& v : *a)
      for (double x : v)
        if (!std::isfinite(x)) throw InputError(path, "non-finite parameter in checkpoint");
  return c;
}

double scheduled_lr(double lr, int step, const TrainOptions& opt) {
  if (opt.schedule == TrainOptions::Schedule::kConstant || opt.steps <= 0) return lr;
  const double f = opt.lr_floor, x = double(std::min(step, opt.steps)) / double(opt.steps);
  return lr * (f + (1 - f) * 0.5 * (1 + std::cos(M_PI * x)));
}

std::vector<double> greedy_costs(const CloudSet& set, const NeuralConfig& cfg) {
  std::vector<double> out;
  for (size_t i = 0; i < set.clouds.size(); ++i) {
    std::vector<Vec3> p(set.clouds[i].size());
    for (size_t j = 0; j < p.size(); ++j)
      p[j] = Vec3(float(set.clouds[i][j][0]), float(set.clouds[i][j][1]), float(set.clouds[i][j][2]));
    const Box6& r = set.roots[i];
    Bounds box{Vec3(float(r[0]), float(r[1]), float(r[2])), Vec3(float(r[3]), float(r[4]), float(r[5]))};
    CostModel cm(cfg.cost, Bounds{Vec3(0.0f), Vec3(1.0f)});  // root space: r is already normalised
    GreedyOptions g;
    g.max_depth = cfg.depth;
    g.complete = !cfg.leaf_option;
    std::vector<uint32_t> ids(p.size());
    for (size_t j = 0; j < ids.size(); ++j) ids[j] = uint32_t(j);
    if (cfg.surface_radius > 0) {
      // The model's own objective: the greedy surface-VVH top, priced with the same weights.
      SvhOptions s;
      s.radius = float(cfg.surface_radius);
      s.max_depth = cfg.depth;
      s.min_leaf = 1;
      s.cost_traversal = cfg.cost.cost_traversal;
      s.cost_intersect = cfg.cost.cost_intersect;
      KdTree t = build_svh_points(p, ids, box, s);
      out.push_back(surface_local_cost(t, p, s.radius, s.cost_traversal, s.cost_intersect));
      continue;
    }
    KdTree t = build_greedy_points(p, ids, box, cm, g);
    out.push_back(top_tree_cost(t, cm, p).normalised);
  }
  return out;
}

namespace {
double mean_neural_cost(NeuralCl& net, const CloudSet& set) {
  double sum = 0;
  const size_t B = 32;
  for (size_t b = 0; b < set.clouds.size(); b += B) {
    size_t e = std::min(set.clouds.size(), b + B);
    std::vector<Cloud> c(set.clouds.begin() + long(b), set.clouds.begin() + long(e));
    std::vector<Box6> r(set.roots.begin() + long(b), set.roots.begin() + long(e));
    LossParts lp = net.forward(c, r);
    for (double x : lp.normalised) sum += x;
  }
  return sum / double(set.clouds.size());
}

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / double(v.size());
}
}  // namespace

Validation validate(NeuralCl& net, const CloudSet& set, const NeuralConfig& cfg,
                    const std::vector<double>* greedy_cache) {
  Validation v;
  v.neural = mean_neural_cost(net, set);
  v.greedy = mean(greedy_cache ? *greedy_cache : greedy_costs(set, cfg));
  return v;
}

namespace {
// Validation of the current parameters: the test set (reported) and, when the dataset has one,
// the validation set (early stopping reads it; the test set never steers the run).
struct Evaluator {
  NeuralCl& net;
  const Dataset& ds;
  const NeuralConfig& cfg;
  std::vector<double> greedy_test = greedy_costs(ds.test, cfg), greedy_val = greedy_costs(ds.val, cfg);
  Validation operator()(int step) {
    Validation v = validate(net, ds.test, cfg, &greedy_test);
    v.step = step;
    if (!ds.val.clouds.empty()) {
      v.val_neural = mean_neural_cost(net, ds.val);
      v.val_greedy = mean(greedy_val);
    }
    return v;
  }
};

// One step: forward, backward, the global gradient norm (clipped when asked), Adam at the
// scheduled rate. Returns the loss parts; `gn` and `scale` say what the clip saw and did.
LossParts train_step(NeuralCl& net, const Dataset& ds, const TrainConfig& cfg, const TrainOptions& opt, int step,
                     double& gn, double& scale, double& lr) {
  const size_t n = ds.train.clouds.size(), B = std::min<size_t>(size_t(cfg.batch), n);
  std::vector<Cloud> clouds;
  std::vector<Box6> roots;
  for (size_t i : batch_of(step, n, B, opt.seed))
    clouds.push_back(ds.train.clouds[i]), roots.push_back(ds.train.roots[i]);
  LossParts lp = net.forward(clouds, roots);
  if (!std::isfinite(lp.total()))
    throw InternalError("training: non-finite loss at step " + std::to_string(step) + " (tree " +
                        std::to_string(lp.tree) + ", bound " + std::to_string(lp.bound) + ")");
  net.zero_grads();
  net.backward();
  gn = 0;
  for (const auto& v : net.grads())
    for (double x : v) gn += x * x;
  gn = std::sqrt(gn);
  if (!std::isfinite(gn)) throw InternalError("training: non-finite gradient at step " + std::to_string(step));
  scale = opt.clip > 0 && gn > opt.clip ? opt.clip / gn : 1.0;
  lr = scheduled_lr(cfg.lr, step, opt);
  net.adam(lr, step + 1, scale);
  return lp;
}

void print_progress(const TrainOptions& opt, int step, int start, double elapsed_s, const LossParts& lp,
                    const Validation& last) {
  double eta = elapsed_s / double(step + 1 - start) * double(opt.steps - step - 1);
  int done = int(30.0 * (step + 1) / std::max(1, opt.steps));
  std::fprintf(stderr, "\r[%.*s%*s] step %d/%d ETA %s loss %.5f (tree %.5f bound %.2g)", done,
               "##############################", 30 - done, "", step + 1, opt.steps, fmt_time(eta).c_str(), lp.total(),
               lp.tree, lp.bound);
  if (last.step) std::fprintf(stderr, " val %.4f = %.3fx greedy", last.neural, last.ratio());
  if (last.val_greedy > 0) std::fprintf(stderr, " (validation %.3fx)", last.val_ratio());
  std::fflush(stderr);
}
}  // namespace

TrainResult run_training(const TrainConfig& cfg, const Dataset& ds, NeuralCl& net, const TrainOptions& opt) {
  TrainResult res;
  Timer wall;
  int start = 0, since_best = 0;
  if (!opt.resume.empty()) {
    Checkpoint c = load_checkpoint(opt.resume);
    if (c.config_json != cfg.json)
      throw InputError(opt.resume, "checkpoint was written with a different trainer config");
    if (c.seed != opt.seed)
      throw InputError(opt.resume, "checkpoint seed " + std::to_string(c.seed) + " differs from --seed");
    if (c.data_key != opt.data_key)
      throw InputError(opt.resume, "checkpoint was written over another dataset ('" + c.data_key + "', this run '" +
                                       opt.data_key + "': --data-seed and --val-fraction must match)");
    net.set_params(c.params);
    net.set_adam_state(c.m, c.v);
    start = c.step;
    res.loss = c.loss;
    res.best_step = c.best_step, res.best_val = c.best_val, res.best_params = c.best_params, since_best = c.since_best;
  } else {
    net.set_params(opt.init.empty() ? init_params(cfg.model, opt.seed) : opt.init);
  }
  Evaluator evaluate{net, ds, cfg.model};
  const bool early = !ds.val.clouds.empty();
  std::ofstream csv;
  if (!opt.log_csv.empty()) {
    csv.open(opt.log_csv, start > 0 ? std::ios::app : std::ios::trunc);
    if (!csv) throw InputError(opt.log_csv, "cannot open log for writing");
    if (start == 0) csv << "step,epoch,loss_tree,loss_bound,grad_norm,lr,ms_per_step\n";
  }
  auto checkpoint = [&](int step) {
    if (opt.checkpoint.empty()) return;
    Checkpoint c{step,     opt.seed,      cfg.json,   net.params(), net.adam_m(),    net.adam_v(),
                 res.loss, res.best_step, since_best, res.best_val, res.best_params, opt.data_key};
    save_checkpoint(c, opt.checkpoint);
  };
  // An evaluation: recorded, and with a validation set it may become the best or use up patience.
  auto record = [&](const Validation& v) {
    res.validation.push_back(v);
    if (!early) return false;
    if (res.best_params.empty() || v.val_ratio() < res.best_val) {
      res.best_step = v.step, res.best_val = v.val_ratio(), res.best_params = net.params(), since_best = 0;
      return false;
    }
    return opt.patience > 0 && ++since_best >= opt.patience;
  };
  const size_t per_epoch =
      std::max<size_t>(1, ds.train.clouds.size() / std::min<size_t>(size_t(cfg.batch), ds.train.clouds.size()));
  Validation last{};
  int step = start;
  for (; step < opt.steps; ++step) {
    Timer t;
    double gn = 0, scale = 1, lr = cfg.lr;
    LossParts lp = train_step(net, ds, cfg, opt, step, gn, scale, lr);
    res.clipped_steps += scale < 1;
    double ms = t.ms();
    res.loss.push_back(lp.total());
    if (csv)
      csv << step + 1 << "," << size_t(step) / per_epoch << "," << lp.tree << "," << lp.bound << "," << gn << "," << lr
          << "," << ms << "\n"
          << std::flush;  // a killed run keeps its log
    bool impatient = false;
    if ((step + 1) % cfg.eval_every == 0 || step + 1 == opt.steps) impatient = record(last = evaluate(step + 1));
    if ((step + 1) % opt.checkpoint_every == 0) checkpoint(step + 1);
    if (opt.progress) print_progress(opt, step, start, wall.ms() / 1e3, lp, last);
    bool stop = (opt.max_minutes > 0 && wall.ms() > opt.max_minutes * 60e3) || (opt.stop && opt.stop());
    if (stop || impatient) {
      res.stopped_early = step + 1 < opt.steps;
      res.stop_reason = impatient ? "patience" : "max-minutes or stop";
      if (last.step != step + 1) record(last = evaluate(step + 1));  // a stopped run reports what it stopped with
      ++step;
      break;
    }
  }
  if (opt.progress) std::fprintf(stderr, "\n");
  res.steps_done = step;
  checkpoint(step);
  res.wall_s = wall.ms() / 1e3;
  return res;
}

}  // namespace nkd::train
