// SPDX-License-Identifier: MIT
// The neural ops as cases that run through either path, shared by the op tests
// (tests/neural/test_ops.cpp: TEST(<Op>, ...)) and the op bench (bench/bench_ops.cpp): every op's
// inputs come from the reference's whole forward and backward over a batch of clouds, so an op run
// alone must reproduce the arrays the whole pass gave. Each case's body is written once, as a
// generic lambda over the executor (ref::Host or ops::Device), so both paths call the op with the
// same arguments.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "neural_ref.h"
#include "nkd/neural/ops.h"

namespace nkd::ref::cases {

/// Encoder parameters for gradient tests: He-uniform weights (the last layer scaled by
/// last_scale) and small non-zero biases, so that no ReLU input sits exactly at its kink.
std::vector<double> encoder_params(const EncoderConfig& c, uint64_t seed, double last_scale, double bias_scale);
/// m points in [0, 1]^3: two anisotropic Gaussian clusters in x and y, uniform in [0, 0.6] in z.
std::vector<std::array<double, 3>> clustered_cloud(size_t m, uint64_t seed);

/// The reference's whole pass over B clouds of M points: every level joined over the batch, the
/// encoders' parameters and their gradients.
struct State {
  NeuralConfig cfg;
  Points pts;
  std::vector<Level> lv;  ///< d + 1 levels after the forward and the backward
  std::vector<std::vector<double>> params, grads;
};
/// B clouds of M clustered points (seeded); parameters drawn as the tests draw them.
State make_state(const NeuralConfig& cfg, size_t B, size_t M, uint64_t seed);

/// The same state's points and parameters on a device.
struct DeviceState {
  ops::DevicePoints pts;
  std::vector<ops::DeviceParams> params;
};
DeviceState upload_state(ops::Device& x, const State& s);
/// Flat per-level parameters as per-layer buffers, and back.
ops::DeviceParams device_params(ops::Device& x, const EncoderConfig& c, const std::vector<double>& flat);
std::vector<double> host_params(ops::Device& x, const EncoderConfig& c, const ops::DeviceParams& p);

/// One tree op on level L = lv[level] and C = lv[level + 1] (C unused by the leaf ops, which run on
/// the last level with L = C). `outputs` names the arrays it writes, "C." for the child level's;
/// they are poisoned (NaN, 0xffffffff) before it runs, except those it adds into (`accumulates`),
/// which start at zero or at what `before` sets, their values before the op in the whole pass. `later` are outputs that
/// later ops of the whole pass add into (grad_box): compared between the paths, not with the whole pass.
struct OpCase {
  std::string op;
  int level = 0;
  std::vector<std::string> outputs, accumulates, later;
  /// Sets what the accumulated outputs held before the op in the whole pass, where not zero.
  std::function<void(const State&, Level& L, Level& C)> before;
  std::function<void(Host&, const State&, Level&, Level&)> host;
  std::function<void(ops::Device&, const State&, const DeviceState&, ops::DeviceLevel&, ops::DeviceLevel&)> device;
};
/// Every tree op of the forward and the backward, at the levels where the config runs them.
std::vector<OpCase> tree_op_cases(const NeuralConfig& cfg);

/// L and C for a case: copies of the state's levels with the outputs poisoned.
void prepare(const OpCase& c, const State& s, Level& L, Level& C);
/// Reads every array of a device level (penalty and lambda_in included) into a host level.
Level download_all(ops::Device& x, const ops::DeviceLevel& L, bool inner);

}  // namespace nkd::ref::cases
