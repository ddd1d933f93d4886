// SPDX-License-Identifier: MIT
// Training configuration and datasets (paper §6.1): for each training scene a shallow k-d tree
// over its samples, M samples from every node except the root (nn: area-weighted surface
// samples; rt: a triangle uniformly, then a point on it), each cloud plus `rotations` random
// rotations; the test set holds every scene's whole-scene cloud (never a training cloud, since the
// root is excluded) and every node cloud of the held-out scenes. Deterministic in the seed.
#pragma once
#include <string>
#include <vector>

#include "nkd/neural/config.h"
#include "nkd/neural/neural_cl.h"

namespace nkd::train {

struct TrainConfig {
  std::string task = "nn";
  NeuralConfig model;
  std::vector<std::string> train_scenes, test_scenes;
  size_t scene_points = 200000;
  int dataset_depth = 3;
  size_t samples = 2048;
  int rotations = 2;
  int batch = 64;
  double lr = 1e-4;
  int steps = 2000;
  int eval_every = 100;
  std::string json;  ///< the file's text, copied into checkpoints and models
};

/// Reads and validates a trainer config; errors name the file and the field.
TrainConfig load_train_config(const std::string& path);

struct CloudSet {
  std::vector<Cloud> clouds;       ///< root space
  std::vector<Box6> roots;         ///< their boxes
  std::vector<std::string> names;  ///< scene:node[:rotation]
};

struct Dataset {
  CloudSet train, test;
  CloudSet val;  ///< carved out of train by split_validation; empty unless asked for
};

/// Moves round(fraction x nodes) of the training nodes (at least one, never all) with every
/// rotation of each into ds.val. Which nodes is fixed by a hash of their names, not by the seed,
/// so runs from different seeds validate on the same nodes.
void split_validation(Dataset& ds, double fraction);

/// Builds the dataset from `scenes_dir`; progress lines go to stderr when `verbose`.
Dataset build_dataset(const TrainConfig& cfg, const std::string& scenes_dir, uint64_t seed, bool verbose);

/// Root-space cloud of world points: the box scaled to max extent 1 (RootTransform).
void to_cloud(const std::vector<Vec3>& world, Cloud& cloud, Box6& root);

}  // namespace nkd::train
