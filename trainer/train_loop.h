// SPDX-License-Identifier: MIT
// The training loop (paper §4.2, §6): Adam on Eq. 11 over shuffled batches, validation against the
// greedy top tree on the same test clouds, a progress line with ETA on stderr, a CSV log
// (step,epoch,loss_tree,loss_bound,grad_norm,lr,ms_per_step), checkpoints and exact --resume.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "dataset.h"
#include "nkd/neural/neural_cl.h"

namespace nkd::train {

struct TrainOptions {
  int steps = 0;  ///< total steps (the run ends there; resume continues to it)
  uint64_t seed = 1;
  std::string checkpoint;  ///< written every checkpoint_every steps and at the end ("" = none)
  int checkpoint_every = 100;
  std::string resume;  ///< checkpoint to continue from
  /// Parameters to start from instead of init_params (--init MODEL: fine-tuning); fresh Adam state.
  std::vector<std::vector<double>> init;
  std::string log_csv;
  double max_minutes = 0;  ///< stop early (and checkpoint) after this wall time; 0 = no limit
  /// Asked after every step; true stops the run there as max_minutes does (checkpoint, result).
  /// nkd-train sets it from SIGINT / SIGTERM, so Ctrl-C keeps the steps done.
  std::function<bool()> stop;
  bool progress = true;
  // Guards (docs/results/stability.md, training half). All off by default: a run without them is
  // step for step the run it was before they existed.
  double clip = 0;  ///< scale the gradient to this global L2 norm when it is larger (0 = off)
  /// kCosine: step s of `steps` uses lr (f + (1 - f) (1 + cos(pi s / steps)) / 2), f = lr_floor.
  enum class Schedule { kConstant, kCosine } schedule = Schedule::kConstant;
  double lr_floor = 0.05;
  /// With a validation set (Dataset::val non-empty): stop after this many evaluations without a
  /// lower validation cost (0 = never stop on it). The best parameters are kept either way.
  int patience = 0;
  /// What the dataset was built from beyond the config and seed (nkd-train: a --data-seed other
  /// than --seed, a --val-fraction), "" for the default; a checkpoint must match it to resume.
  std::string data_key;
};

/// The learning rate of step `step` (from 0) of a run of `steps` under the options' schedule.
double scheduled_lr(double lr, int step, const TrainOptions& opt);

struct Validation {
  int step = 0;
  double neural = 0;  ///< mean normalised cost of the recursive tree (forward's minimum) on the test clouds
  double greedy = 0;  ///< mean normalised cost of the greedy top tree at the same depth
  double ratio() const { return greedy > 0 ? neural / greedy : 0; }
  /// The same on the validation set (0 when the dataset has none): what early stopping reads.
  double val_neural = 0, val_greedy = 0;
  double val_ratio() const { return val_greedy > 0 ? val_neural / val_greedy : 0; }
};

struct TrainResult {
  int steps_done = 0;
  double wall_s = 0;
  std::vector<double> loss;  ///< per step
  std::vector<Validation> validation;
  bool stopped_early = false;
  std::string stop_reason;  ///< "", "max-minutes or stop", "patience"
  int clipped_steps = 0;    ///< steps whose gradient the clip scaled (this process's steps)
  /// With a validation set: the parameters of the evaluation with the lowest validation cost.
  int best_step = 0;
  double best_val = 0;
  std::vector<std::vector<double>> best_params;
};

struct Checkpoint {
  int step = 0;
  uint64_t seed = 0;
  std::string config_json;
  std::vector<std::vector<double>> params, m, v;
  std::vector<double> loss;
  /// Early stopping's state (empty best_params: none), so a resumed run keeps the same best.
  int best_step = 0, since_best = 0;
  double best_val = 0;
  std::vector<std::vector<double>> best_params;
  std::string data_key;  ///< TrainOptions::data_key of the run that wrote it
};
void save_checkpoint(const Checkpoint& c, const std::string& path);
Checkpoint load_checkpoint(const std::string& path);

/// Mean normalised costs on a cloud set: the network's (recursive minimum) and the greedy top tree's.
Validation validate(NeuralCl& net, const CloudSet& set, const NeuralConfig& cfg,
                    const std::vector<double>* greedy_cache);
/// Normalised cost of the greedy top tree (depth d, cost termination) on each cloud.
std::vector<double> greedy_costs(const CloudSet& set, const NeuralConfig& cfg);

TrainResult run_training(const TrainConfig& cfg, const Dataset& ds, NeuralCl& net, const TrainOptions& opt);

}  // namespace nkd::train
