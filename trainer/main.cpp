// SPDX-License-Identifier: MIT
// nkd-train: trains a neural top-tree model from a config (trainer/configs/*.json) on the shared
// scenes and writes a .nkdm model with a sidecar JSON. Exit codes: 0 ok, 1 runtime error, 2 bad
// usage or config.
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "dataset.h"
#include "nkd/app/args.h"
#include "nkd/cl/context.h"
#include "nkd/core/timer.h"
#include "nkd/io/scenes.h"
#include "nkd/neural/model.h"
#include "train_loop.h"

using namespace nkd;

namespace {
// SIGINT / SIGTERM: the loop stops after the step in progress and the run ends as with
// --max-minutes (checkpoint, model, summary); a second signal ends the process at once.
volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_stop_signal(int sig) {
  g_stop = 1;
  std::signal(sig, SIG_DFL);
}

const char* kUsage =
    "usage: nkd-train --config FILE [--scenes DIR] [--out model.nkdm] [--steps N] [--seed S]\n"
    "                 [--checkpoint ck.nkdc] [--checkpoint-every K] [--resume ck.nkdc | --init model.nkdm]\n"
    "                 [--log log.csv]"
    " [--max-minutes T] [--lr X] [--device SELECTOR] [--fp64] [--quiet] [--json]\n"
    "                 [--data-seed S] [--clip G] [--lr-schedule constant|cosine] [--lr-floor F]\n"
    "                 [--val-fraction F [--patience K]]\n"
    "Builds the dataset (paper §6.1) from the config's scenes, trains with Adam on Eq. 11 and writes\n"
    "the model and MODEL.json (command, scenes, steps, wall time, validation). Progress on stderr,\n"
    "a JSON summary on stdout with --json. --init starts from a model's parameters (same task, depth,\n"
    "cost and encoder as the config; fresh optimiser state), to fine-tune it. Ctrl-C (SIGINT) or\n"
    "SIGTERM stops after the current step and writes the checkpoint, model and summary as\n"
    "--max-minutes does; a second one ends the process at once.\n"
    "Seeds: --seed sets the initial parameters and the batch order, --data-seed (default: --seed)\n"
    "the dataset's samples and rotations. Guards, all off by default: --clip scales the gradient to\n"
    "global L2 norm G when it is larger; --lr-schedule cosine decays the rate to F x lr (--lr-floor,\n"
    "default 0.05) over --steps; --val-fraction holds out that share of the training nodes (every\n"
    "rotation of each) as a validation set, writes the parameters of the evaluation with the\n"
    "lowest validation cost as the model, and with --patience stops after K evaluations without a\n"
    "lower one. The test set is reported, never used to choose.\n"
    "Exit codes: 0 ok, 1 runtime error, 2 bad usage/config.\n";
}  // namespace

int main(int argc, char** argv) {
  try {
    cli::Args args(
        argc, argv, 1, {"fp64", "quiet", "json", "help"},
        {"config", "scenes", "out", "steps", "seed", "checkpoint", "checkpoint-every", "resume", "log", "max-minutes",
         "device", "lr", "init", "data-seed", "clip", "lr-schedule", "lr-floor", "val-fraction", "patience"});
    if (args.flag("help")) {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (!args.has("config")) throw cli::UsageError("--config is required");
    train::TrainConfig cfg;
    try {
      cfg = train::load_train_config(args.str("config", ""));
    } catch (const InputError& e) {
      std::fprintf(stderr, "nkd-train: error: %s\n", e.what());
      return 2;
    }
    // --lr overrides the config's rate (e.g. a lower rate to finish a run with --resume); the
    // command, recorded in the model's sidecar, says so.
    cfg.lr = args.real("lr", cfg.lr, 1e-9, 1.0);
    std::string dir = args.str("scenes", shared_scenes_dir());
    if (dir.empty()) throw cli::UsageError("no scene folder: pass --scenes or set NKD_SCENES");
    train::TrainOptions opt;
    opt.steps = int(args.integer("steps", cfg.steps, 0, 100000000));
    opt.seed = uint64_t(args.integer("seed", 1, 0, 1ll << 62));
    opt.checkpoint = args.str("checkpoint", "");
    opt.checkpoint_every = int(args.integer("checkpoint-every", 100, 1, 100000000));
    opt.resume = args.str("resume", "");
    opt.log_csv = args.str("log", "");
    opt.max_minutes = args.real("max-minutes", 0, 0, 1e6);
    opt.progress = !args.flag("quiet");
    opt.stop = [] { return g_stop != 0; };
    const uint64_t data_seed = uint64_t(args.integer("data-seed", (long long)(opt.seed), 0, 1ll << 62));
    opt.clip = args.real("clip", 0, 0, 1e30);
    const std::string schedule = args.str("lr-schedule", "constant");
    if (schedule != "constant" && schedule != "cosine")
      throw cli::UsageError("--lr-schedule: '" + schedule + "' (expected constant or cosine)");
    opt.schedule =
        schedule == "cosine" ? train::TrainOptions::Schedule::kCosine : train::TrainOptions::Schedule::kConstant;
    opt.lr_floor = args.real("lr-floor", 0.05, 0, 1);
    const double val_fraction = args.real("val-fraction", 0, 0, 0.9);
    opt.patience = int(args.integer("patience", 0, 0, 1000000));
    if (opt.patience > 0 && val_fraction == 0) throw cli::UsageError("--patience needs --val-fraction");
    std::string out = args.str("out", "");
    if (args.has("init")) {
      if (!opt.resume.empty()) throw cli::UsageError("--init and --resume exclude each other");
      const std::string path = args.str("init", "");
      NeuralModel m;
      try {
        m = load_model(path, cfg.task);
      } catch (const InputError& e) {
        std::fprintf(stderr, "nkd-train: error: %s\n", e.what());
        return 2;
      }
      const NeuralConfig& a = m.config;
      const NeuralConfig& b = cfg.model;
      if (a.depth != b.depth || a.cost.kind != b.cost.kind || a.encoder.arch != b.encoder.arch ||
          a.encoder.hist_bins != b.encoder.hist_bins || a.encoder.hidden != b.encoder.hidden ||
          a.encoder.point_widths != b.encoder.point_widths || a.encoder.context != b.encoder.context) {
        std::fprintf(stderr,
                     "nkd-train: error: %s: model's depth, cost or encoder (architecture, bins, widths, "
                     "context inputs) differ from the config's\n",
                     path.c_str());
        return 2;
      }
      opt.init = m.params;
    }

    Timer t;
    train::Dataset ds = train::build_dataset(cfg, dir, data_seed, opt.progress);
    try {
      train::split_validation(ds, val_fraction);
    } catch (const InvalidArgument& e) {
      throw InputError(args.str("config", ""), std::string("--val-fraction: ") + e.what());
    }
    if (data_seed != opt.seed || val_fraction > 0)
      opt.data_key = "data seed " + std::to_string(data_seed) + ", validation fraction " + std::to_string(val_fraction);
    double ms_dataset = t.ms();
    cl::Context ctx(args.str("device", ""));
    if (opt.progress)
      std::fprintf(stderr,
                   "nkd-train: %zu training / %zu validation / %zu test clouds, device %s, %zu parameters per level\n",
                   ds.train.clouds.size(), ds.val.clouds.size(), ds.test.clouds.size(), ctx.info().name.c_str(),
                   cfg.model.encoder.parameter_count());
    NeuralCl net(ctx, cfg.model, args.flag("fp64"));
    std::signal(SIGINT, on_stop_signal);
    std::signal(SIGTERM, on_stop_signal);
    train::TrainResult r = train::run_training(cfg, ds, net, opt);
    if (!ctx.profile().empty()) ctx.print_profile();

    std::string command;
    for (int i = 0; i < argc; ++i) command += (i ? " " : "") + std::string(argv[i]);
    nlohmann::json val = nlohmann::json::array();
    for (const auto& v : r.validation) {
      val.push_back({{"step", v.step}, {"neural", v.neural}, {"greedy", v.greedy}, {"ratio", v.ratio()}});
      if (v.val_greedy > 0) val.back()["val_ratio"] = v.val_ratio();
    }
    const bool keep_best = !r.best_params.empty();
    nlohmann::json guards = {
        {"clip", opt.clip},         {"clipped_steps", r.clipped_steps}, {"lr_schedule", schedule},
        {"lr_floor", opt.lr_floor}, {"val_fraction", val_fraction},     {"val_clouds", ds.val.clouds.size()},
        {"patience", opt.patience}, {"stop_reason", r.stop_reason}};
    if (keep_best) guards["best"] = {{"step", r.best_step}, {"val_ratio", r.best_val}};
    guards["model_step"] = keep_best ? r.best_step : r.steps_done;  // whose parameters the model holds
    nlohmann::json summary = {{"command", command},
                              {"config", nlohmann::json::parse(cfg.json)},
                              {"seed", opt.seed},
                              {"data_seed", data_seed},
                              {"guards", guards},
                              {"steps", r.steps_done},
                              {"stopped_early", r.stopped_early},
                              {"wall_s", r.wall_s},
                              {"dataset_ms", ms_dataset},
                              {"train_clouds", ds.train.clouds.size()},
                              {"test_clouds", ds.test.clouds.size()},
                              {"device", ctx.info().name},
                              {"final_loss", r.loss.empty() ? 0.0 : r.loss.back()},
                              {"validation", val}};
    if (!out.empty()) {
      NeuralModel m;
      m.config = cfg.model;
      m.task = cfg.task;
      m.metadata = summary.dump();
      m.params = keep_best ? r.best_params : net.params();  // with a validation set: its best evaluation
      save_model(m, out);
      std::ofstream(out + ".json") << summary.dump(2) << "\n";
    }
    if (args.flag("json")) std::cout << summary.dump(2) << "\n";
    return 0;
  } catch (const cli::UsageError& e) {
    std::fprintf(stderr, "nkd-train: error: %s\n%s", e.what(), kUsage);
    return 2;
  } catch (const InvalidArgument& e) {
    std::fprintf(stderr, "nkd-train: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "nkd-train: error: %s\n", e.what());
    return 1;
  }
}
