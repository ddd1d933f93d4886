// SPDX-License-Identifier: MIT
// nkd-train's library: a smoke run on a tiny dataset (the loss falls), checkpoints that round-trip
// bit for bit, --resume that continues exactly as an uninterrupted run (after --steps or a stop),
// --init (fine-tuning) from given parameters, and model files that are truncated, of another
// version, for another task or holding NaN weights rejected with clear errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "dataset.h"
#include "nkd/cl/context.h"
#include "nkd/core/error.h"
#include "nkd/io/scenes.h"
#include "nkd/neural/model.h"
#include "test_support.h"
#include "train_loop.h"

using namespace nkd;
using namespace nkd::train;

namespace {

std::string tiny_config_file(const std::string& dir) {
  std::string path = dir + "/tiny.json";
  test::write_text(path, R"({"task": "nn",
    "model": {"depth": 2, "cost": "vvh", "radius": 1e-3, "encoder": {"arch": "compact", "hist_bins": 8, "hidden": [8]}},
    "train_scenes": ["fzk_haus_ifc.glb"], "test_scenes": ["oa_sago2.glb"], "scene_points": 20000,
    "dataset_depth": 1, "samples": 256, "rotations": 1, "batch": 4, "lr": 1e-2, "steps": 8, "eval_every": 4})");
  return path;
}

struct Fixture {
  std::string dir = test::temp_dir();
  TrainConfig cfg;
  Dataset ds;
  bool ok = false;
  Fixture() {
    std::string scenes = shared_scenes_dir();
    if (scenes.empty()) return;
    cfg = load_train_config(tiny_config_file(dir));
    ds = build_dataset(cfg, scenes, 3, false);
    ok = true;
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

cl::Context* device() { return test::opencl_device(); }

TrainOptions quiet(int steps) {
  TrainOptions o;
  o.steps = steps;
  o.seed = 3;
  o.progress = false;
  return o;
}

}  // namespace

TEST(Trainer, SmokeRunLossFalls) {
  Fixture& f = fixture();
  cl::Context* ctx = device();
  if (!f.ok || !ctx) GTEST_SKIP() << "needs ../shared/scenes and an OpenCL device";
  EXPECT_EQ(f.ds.train.clouds.size(), 4u);  // 2 nodes x (1 + 1 rotation)
  EXPECT_GE(f.ds.test.clouds.size(), 5u);
  NeuralCl net(*ctx, f.cfg.model);
  TrainResult r = run_training(f.cfg, f.ds, net, quiet(12));
  ASSERT_EQ(r.loss.size(), 12u);
  double first = r.loss[0] + r.loss[1], last = r.loss[10] + r.loss[11];
  EXPECT_LT(last, first) << "the loss should fall on a batch it sees every step";
  EXPECT_EQ(r.validation.size(), 3u);
  for (double l : r.loss) EXPECT_TRUE(std::isfinite(l));
}

TEST(Trainer, CheckpointRoundTripsBitForBit) {
  Fixture& f = fixture();
  Checkpoint c;
  c.step = 7;
  c.seed = 11;
  c.config_json = "{\"a\": 1}";
  c.params = {{1.0, -2.5, 1e-300}, {3.0, 0.1, -0.0}};
  c.m = {{0.5, 0.25, 0.125}, {1, 2, 3}};
  c.v = {{9, 8, 7}, {6, 5, 4}};
  c.loss = {0.1, 0.05};
  save_checkpoint(c, f.dir + "/c.nkdc");
  Checkpoint d = load_checkpoint(f.dir + "/c.nkdc");
  EXPECT_EQ(d.step, 7);
  EXPECT_EQ(d.seed, 11u);
  EXPECT_EQ(d.config_json, c.config_json);
  EXPECT_EQ(std::memcmp(d.params[0].data(), c.params[0].data(), 24), 0);
  EXPECT_EQ(d.params, c.params);
  EXPECT_EQ(d.m, c.m);
  EXPECT_EQ(d.v, c.v);
  EXPECT_EQ(d.loss, c.loss);
  // Truncated checkpoints are refused.
  std::ifstream in(f.dir + "/c.nkdc", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  test::write_text(f.dir + "/cut.nkdc", bytes.substr(0, bytes.size() - 5));
  EXPECT_THROW(load_checkpoint(f.dir + "/cut.nkdc"), InputError);
}

TEST(Trainer, ResumeContinuesExactlyAsAnUninterruptedRunAfterAStepLimitOrAStop) {
  Fixture& f = fixture();
  cl::Context* ctx = device();
  if (!f.ok || !ctx) GTEST_SKIP() << "needs ../shared/scenes and an OpenCL device";
  NeuralCl a(*ctx, f.cfg.model);
  TrainResult ra = run_training(f.cfg, f.ds, a, quiet(6));
  auto pa = a.params();

  NeuralCl b(*ctx, f.cfg.model);
  TrainOptions o = quiet(3);
  o.checkpoint = f.dir + "/resume.nkdc";
  run_training(f.cfg, f.ds, b, o);
  NeuralCl c(*ctx, f.cfg.model);
  TrainOptions o2 = quiet(6);
  o2.resume = f.dir + "/resume.nkdc";
  TrainResult rc = run_training(f.cfg, f.ds, c, o2);
  EXPECT_EQ(c.params(), pa) << "parameters after 3 + 3 steps must equal those after 6";
  EXPECT_EQ(rc.loss, ra.loss);
  // A stop (nkd-train's Ctrl-C) during step 2 ends the run there with a checkpoint that resumes
  // to the same parameters.
  NeuralCl d(*ctx, f.cfg.model);
  TrainOptions os = quiet(6);
  os.checkpoint = f.dir + "/stopped.nkdc";
  os.checkpoint_every = 100;  // only the stop writes one
  int asked = 0;
  os.stop = [&] { return ++asked == 2; };
  TrainResult rd = run_training(f.cfg, f.ds, d, os);
  EXPECT_TRUE(rd.stopped_early);
  EXPECT_EQ(rd.steps_done, 2);
  EXPECT_EQ(load_checkpoint(os.checkpoint).step, 2);
  ASSERT_FALSE(rd.validation.empty()) << "a stopped run validates what it stopped with";
  EXPECT_EQ(rd.validation.back().step, 2);  // eval_every is 4: this one is the stop's
  EXPECT_GT(rd.validation.back().neural, 0.0);
  NeuralCl e(*ctx, f.cfg.model);
  o2.resume = os.checkpoint;
  run_training(f.cfg, f.ds, e, o2);
  EXPECT_EQ(e.params(), pa) << "2 steps, stopped, then resumed to 6 must equal 6 uninterrupted";
  // A different seed or config must not resume silently.
  TrainOptions o3 = quiet(6);
  o3.resume = f.dir + "/resume.nkdc";
  o3.seed = 4;
  EXPECT_THROW(run_training(f.cfg, f.ds, c, o3), InputError);
}

TEST(Trainer, InitStartsFromTheGivenParameters) {
  Fixture& f = fixture();
  cl::Context* ctx = device();
  if (!f.ok || !ctx) GTEST_SKIP() << "needs ../shared/scenes and an OpenCL device";
  NeuralCl a(*ctx, f.cfg.model);
  TrainResult ra = run_training(f.cfg, f.ds, a, quiet(4));
  // Starting from the seed's own initial parameters is the uninterrupted run, bit for bit.
  NeuralCl b(*ctx, f.cfg.model);
  TrainOptions o = quiet(4);
  o.init = init_params(f.cfg.model, o.seed);
  TrainResult rb = run_training(f.cfg, f.ds, b, o);
  EXPECT_EQ(b.params(), a.params());
  EXPECT_EQ(rb.loss, ra.loss);
  // Starting from trained parameters: the first step already sees them.
  NeuralCl c(*ctx, f.cfg.model);
  TrainOptions o2 = quiet(1);
  o2.init = a.params();
  TrainResult rc = run_training(f.cfg, f.ds, c, o2);
  ASSERT_EQ(rc.loss.size(), 1u);
  EXPECT_NE(rc.loss[0], ra.loss[0]);
}

TEST(ModelFile, RoundTripAndBadFilesGiveClearErrors) {
  Fixture& f = fixture();
  NeuralModel m;
  m.config.depth = 2;
  m.config.encoder.hist_bins = 8;
  m.config.encoder.hidden = {4};
  m.task = "nn";
  m.params = init_params(m.config, 5);
  std::string p = f.dir + "/m.nkdm";
  save_model(m, p);
  NeuralModel back = load_model(p, "nn");
  EXPECT_EQ(back.params, m.params);
  EXPECT_EQ(back.config.encoder.hidden, m.config.encoder.hidden);

  std::ifstream in(p, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  auto expect_error = [&](const std::string& name, const std::string& content, const std::string& what,
                          const std::string& task = "") {
    std::string path = f.dir + "/" + name;
    test::write_text(path, content);
    try {
      load_model(path, task);
      ADD_FAILURE() << name << ": no error";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error("trunc.nkdm", bytes.substr(0, bytes.size() - 8), "size mismatch");
  expect_error("short.nkdm", bytes.substr(0, 6), "bad magic");
  std::string v2 = bytes;
  v2[4] = 2;
  expect_error("v2.nkdm", v2, "model version 2 not supported");
  expect_error("task.nkdm", bytes, "model is for task nn, not rt", "rt");
  std::string nan = bytes;
  double q = std::nan("");
  std::memcpy(&nan[nan.size() - 8], &q, 8);
  expect_error("nan.nkdm", nan, "non-finite parameter");
  std::string bad_json = bytes;
  bad_json[12] = '#';
  expect_error("json.nkdm", bad_json, "malformed model header");
  // A float where an integer belongs (the fuzzer's "hidden": [1.7e113], undefined behaviour in
  // nlohmann's conversion), written over the same bytes so the header's length holds.
  NeuralModel w = m;
  w.config.encoder.hidden = {1000};
  w.params = init_params(w.config, 5);
  save_model(w, p);
  std::ifstream win(p, std::ios::binary);
  std::string wide((std::istreambuf_iterator<char>(win)), {});
  const size_t at = wide.find("\"hidden\":[1000]");
  ASSERT_NE(at, std::string::npos);
  wide.replace(at + 10, 4, "1e99");
  expect_error("float.nkdm", wide, "hidden[0]: 1e+99 is not an integer");
}

TEST(TrainConfig, BadConfigsNameTheProblem) {
  Fixture& f = fixture();
  auto expect_error = [&](const std::string& text, const std::string& what) {
    std::string path = f.dir + "/bad.json";
    test::write_text(path, text);
    try {
      load_train_config(path);
      ADD_FAILURE() << "no error for " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error("{", "malformed JSON");
  expect_error(R"({"task": "nn"})", "train_scenes");
  expect_error(R"({"task": "xx", "train_scenes": ["a"]})", "task 'xx'");
  expect_error(R"({"task": "rt", "train_scenes": ["a"], "model": {"cost": "vvh"}})", "nn trains VVH");
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "model": {"depth": 9}})", "depth 9 outside");
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "batch": 0})", "batch outside");
  // Integer fields are integers in range: nlohmann's own conversion of 2.5 or 1e300 to an int is
  // undefined behaviour (the model-file fuzzer found "hidden": [1.7e113]).
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "steps": 1e300})", "steps: 1e+300 is not an integer");
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "scene_points": -5})", "scene_points: -5 is out of range");
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "model": {"depth": 2.5}})", "depth: 2.5 is not an integer");
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "model": {"encoder": {"hidden": [1.7e113, 16]}}})",
               "hidden[0]: 1.7e+113 is not an integer");
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "model": {"encoder": {"hidden": [16, 99999999999]}}})",
               "hidden[1]: 99999999999 is out of range");
  expect_error(R"({"task": "nn", "train_scenes": ["a"], "model": {"encoder": {"point_widths": 3}}})",
               "point_widths: 3 is not a list");
}

TEST(TrainerGuards, CosineScheduleRunsFromTheRateToItsFloor) {
  TrainOptions o = quiet(100);
  EXPECT_EQ(scheduled_lr(2e-3, 0, o), 2e-3);  // constant: the rate itself
  EXPECT_EQ(scheduled_lr(2e-3, 99, o), 2e-3);
  o.schedule = TrainOptions::Schedule::kCosine;
  o.lr_floor = 0.1;
  EXPECT_DOUBLE_EQ(scheduled_lr(2e-3, 0, o), 2e-3);
  EXPECT_DOUBLE_EQ(scheduled_lr(2e-3, 50, o), 2e-3 * 0.55);
  EXPECT_DOUBLE_EQ(scheduled_lr(2e-3, 100, o), 2e-4);
  for (int s = 1; s < 100; ++s) EXPECT_LT(scheduled_lr(2e-3, s, o), scheduled_lr(2e-3, s - 1, o));
}

TEST(TrainerGuards, ClipAboveTheNormChangesNothingAndBelowItScalesEveryStep) {
  Fixture& f = fixture();
  cl::Context* ctx = device();
  if (!f.ok || !ctx) GTEST_SKIP() << "needs ../shared/scenes and an OpenCL device";
  NeuralCl a(*ctx, f.cfg.model);
  run_training(f.cfg, f.ds, a, quiet(4));
  NeuralCl b(*ctx, f.cfg.model);
  TrainOptions o = quiet(4);
  o.clip = 1e30;
  TrainResult rb = run_training(f.cfg, f.ds, b, o);
  EXPECT_EQ(rb.clipped_steps, 0);
  EXPECT_EQ(b.params(), a.params()) << "a clip no gradient reaches must leave the run bit for bit";
  NeuralCl c(*ctx, f.cfg.model);
  o.clip = 1e-12;
  TrainResult rc = run_training(f.cfg, f.ds, c, o);
  EXPECT_EQ(rc.clipped_steps, 4);
  EXPECT_NE(c.params(), a.params());
  for (const auto& v : c.params())
    for (double x : v) ASSERT_TRUE(std::isfinite(x));
}

TEST(TrainerGuards, ValidationSplitHoldsWholeNodesTheSameForEverySeed) {
  Fixture& f = fixture();
  if (!f.ok) GTEST_SKIP() << "needs ../shared/scenes";
  Dataset d = f.ds;
  split_validation(d, 0.5);
  EXPECT_EQ(d.val.clouds.size(), 2u);  // 1 of the 2 nodes, with its rotation
  EXPECT_EQ(d.train.clouds.size(), 2u);
  auto node = [](const std::string& n) { return n.substr(0, n.rfind(":rot")); };
  for (const auto& v : d.val.names)
    for (const auto& t : d.train.names) EXPECT_NE(node(v), node(t)) << "a node is on both sides";
  Dataset e = build_dataset(f.cfg, shared_scenes_dir(), 9, false);  // another data seed
  split_validation(e, 0.5);
  EXPECT_EQ(e.val.names, d.val.names);
  Dataset one = f.ds;
  split_validation(one, 0.01);  // rounds to 0 nodes: still one held out, one left to train on
  EXPECT_EQ(one.val.clouds.size(), 2u);
  Dataset none = f.ds;
  split_validation(none, 0);
  EXPECT_TRUE(none.val.clouds.empty());
  EXPECT_THROW(split_validation(none, 1.0), InvalidArgument);
}

TEST(TrainerGuards, EarlyStoppingKeepsTheBestEvaluationAndResumesWithIt) {
  Fixture& f = fixture();
  cl::Context* ctx = device();
  if (!f.ok || !ctx) GTEST_SKIP() << "needs ../shared/scenes and an OpenCL device";
  Dataset d = f.ds;
  split_validation(d, 0.5);
  TrainConfig cfg = f.cfg;
  cfg.eval_every = 2;
  NeuralCl a(*ctx, cfg.model);
  TrainOptions o = quiet(8);
  TrainResult ra = run_training(cfg, d, a, o);
  ASSERT_EQ(ra.validation.size(), 4u);
  double lowest = 1e300;
  int at = 0;
  for (const auto& v : ra.validation) {
    EXPECT_GT(v.val_ratio(), 0.0);
    if (v.val_ratio() < lowest) lowest = v.val_ratio(), at = v.step;
  }
  EXPECT_EQ(ra.best_step, at);
  EXPECT_EQ(ra.best_val, lowest);
  NeuralCl b(*ctx, cfg.model);
  run_training(cfg, d, b, quiet(at));
  EXPECT_EQ(ra.best_params, b.params()) << "the kept parameters are those of the best evaluation's step";
  // Interrupted at step 4 and resumed: the same best, the same end.
  NeuralCl c(*ctx, cfg.model);
  TrainOptions oc = quiet(4);
  oc.checkpoint = f.dir + "/best.nkdc";
  run_training(cfg, d, c, oc);
  Checkpoint ck = load_checkpoint(oc.checkpoint);
  EXPECT_FALSE(ck.best_params.empty());
  NeuralCl e(*ctx, cfg.model);
  TrainOptions oe = quiet(8);
  oe.resume = oc.checkpoint;
  TrainResult re = run_training(cfg, d, e, oe);
  EXPECT_EQ(re.best_step, ra.best_step);
  EXPECT_EQ(re.best_params, ra.best_params);
  EXPECT_EQ(e.params(), a.params());
  // A checkpoint over another dataset (another --data-seed or --val-fraction) is refused.
  NeuralCl x(*ctx, cfg.model);
  oe.data_key = "data seed 9, validation fraction 0.5";
  EXPECT_THROW(run_training(cfg, d, x, oe), InputError);
  // Patience 1: the run ends one evaluation after its best, or runs to its last step.
  NeuralCl p(*ctx, cfg.model);
  TrainOptions op = quiet(8);
  op.patience = 1;
  TrainResult rp = run_training(cfg, d, p, op);
  if (rp.stopped_early) {
    EXPECT_EQ(rp.stop_reason, "patience");
    EXPECT_EQ(rp.steps_done, rp.best_step + cfg.eval_every);
  } else {
    EXPECT_EQ(rp.steps_done, 8);
  }
}

// Trained parameters unchanged to the bit by refactors of the kernels, the host layer and the
// loop: tests/trainer/golden/tiny_{nn,rt}.nkdm were written by `nkd-train --config
// tests/trainer/golden/tiny_TASK.json` (20 steps, seed 1; nn with the marginal count gradient, rt
// with the paper's) before the shared constants header and the named count-gradient functions.
// Bit-exactness holds on one kind of device: on another the test is skipped with the reason. PoCL's
// CPU devices are named "pthread-<LLVM target>-<CPU brand>"; the code is compiled for the target,
// so the brand does not count (the files, recorded on an Intel Xeon, hold on an AMD EPYC too), and
// the files hold on the haswell target as well.
namespace {
std::string device_kind(const std::string& name) {
  const size_t dash = name.rfind('-');
  if (name.rfind("pthread-", 0) == 0 && dash != std::string::npos && name.find(' ', dash) != std::string::npos)
    return name.substr(0, dash);
  return name;
}
}  // namespace

TEST(TrainerGolden, TwentyStepsGiveTheRecordedParametersBitForBit) {
  cl::Context* ctx = device();
  std::string scenes = shared_scenes_dir();
  if (scenes.empty() || !ctx) GTEST_SKIP() << "needs ../shared/scenes and an OpenCL device";
  for (const char* task : {"nn", "rt"}) {
    const std::string base = test::source_path(std::string("tests/trainer/golden/tiny_") + task);
    NeuralModel want = load_model(base + ".nkdm", task);
    const std::string recorded_on = nlohmann::json::parse(want.metadata).value("device", "");
    // The kinds the recording holds on: its own, and pthread-haswell (run there at commit 2c8017f:
    // both files equal to the bit).
    const std::string kind = device_kind(ctx->info().name);
    if (kind != device_kind(recorded_on) && kind != "pthread-haswell")
      GTEST_SKIP() << "recorded on '" << recorded_on << "', this device is '" << ctx->info().name << "'";
    TrainConfig cfg = load_train_config(base + ".json");
    Dataset ds = build_dataset(cfg, scenes, 1, false);
    NeuralCl net(*ctx, cfg.model);
    TrainOptions o;
    o.steps = cfg.steps;
    o.seed = 1;
    o.progress = false;
    run_training(cfg, ds, net, o);
    EXPECT_EQ(net.params(), want.params) << task << ": the parameters after " << cfg.steps << " steps changed";
  }
}
