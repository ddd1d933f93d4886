// SPDX-License-Identifier: MIT
// "Model no more than a scene needs" (issue 4.5): choose_neural's small-scene thresholds, depth
// caps from the depth study, --depth overrides capped at the model's depth, a reason every time.
#include <gtest/gtest.h>

#include "nkd/neural/policy.h"

using namespace nkd;

TEST(Policy, SmallScenesGetTheGreedyTop) {
  NeuralChoice nn = choose_neural(Task::kNn, 299999, 5, -1);
  EXPECT_FALSE(nn.neural);
  EXPECT_NE(nn.reason.find("299999 primitives < 300000"), std::string::npos) << nn.reason;
  EXPECT_TRUE(choose_neural(Task::kNn, 300000, 5, -1).neural);
  EXPECT_FALSE(choose_neural(Task::kRt, 49999, 4, -1).neural);
  EXPECT_TRUE(choose_neural(Task::kRt, 50000, 4, -1).neural);
}

TEST(Policy, DepthIsCappedByTheStudyAndTheModel) {
  EXPECT_EQ(choose_neural(Task::kNn, 1000000, 5, -1).depth, 5);
  EXPECT_EQ(choose_neural(Task::kNn, 1000000, 7, -1).depth, 5);  // VVH: samples represent depth 5
  EXPECT_EQ(choose_neural(Task::kRt, 1000000, 6, -1).depth, 4);  // SAH over triangles: depth 4
  EXPECT_EQ(choose_neural(Task::kRt, 1000000, 3, -1).depth, 3);  // never deeper than the model
  NeuralChoice c = choose_neural(Task::kRt, 1000000, 4, -1);
  EXPECT_NE(c.reason.find("depth_study"), std::string::npos) << c.reason;
}

TEST(Policy, DepthOverrideForcesANeuralTopUpToTheModelsDepth) {
  NeuralChoice c = choose_neural(Task::kNn, 1000, 5, 3);  // small, but forced
  EXPECT_TRUE(c.neural);
  EXPECT_EQ(c.depth, 3);
  NeuralChoice d = choose_neural(Task::kRt, 1000000, 4, 6);
  EXPECT_EQ(d.depth, 4);
  EXPECT_NE(d.reason.find("capped at the model's depth 4"), std::string::npos) << d.reason;
}
