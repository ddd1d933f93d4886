#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Seed spread of nn_svh_d5 (issue 20, item 4): its recipe (trainer/configs/nn_svh_d5.json fine-tuned
from models/nn_vvh_d5.nkdm, 1500 steps, rate 1e-3 cosine) run again with --seed 2 and 3 (data seed 1;
from the same initial model the seeds vary the batch order only), each seed's model scored as users
get it: the test cost (the trainer's held-out clouds, from each run's sidecar) and the final cost
of the unchecked surface hybrid (recursive inference, the top expanded by the surface VVH) in the
surface VVH over 100K surface queries, over the surface VVH over all points, on every shared scene
at 1M points (`nkd_bench_svh --costs-only`, deterministic). Seed 1 is the shipped model.

The issue's rule: a configuration whose seeds differ by more than 1 % in mean final cost is not
stable enough to ship. Runs go to docs/results/training/seeds/nn_svh_d5_seed{2,3}.*; the report to
docs/results/seed_study_nn_svh_d5.{json,md}.

  build/venv/bin/python3 scripts/surface_seed_study.py            # trains and scores what is missing
  build/venv/bin/python3 scripts/surface_seed_study.py --report   # the report from the runs only
"""
import json
import os
import statistics
import subprocess

from common import ROOT, md_table, study_main

RUNS = os.path.join("docs", "results", "training", "seeds")
SHIPPED = "models/nn_svh_d5.nkdm"
SEEDS = [2, 3]


def model_path(seed):
    return SHIPPED if seed == 1 else os.path.join(RUNS, f"nn_svh_d5_seed{seed}.nkdm")


def measure(args):
    for seed in SEEDS:
        base = os.path.join(RUNS, f"nn_svh_d5_seed{seed}")
        if not os.path.exists(base + ".nkdm"):
            os.makedirs(RUNS, exist_ok=True)
            subprocess.run(["build/bin/nkd-train", "--config", "trainer/configs/nn_svh_d5.json", "--init",
                            "models/nn_vvh_d5.nkdm", "--steps", "1500", "--lr", "1e-3", "--lr-schedule", "cosine",
                            "--seed", str(seed), "--data-seed", "1", "--out", base + ".nkdm", "--log", base + ".csv",
                            "--quiet"], check=True, cwd=ROOT)
    for name, models in (("1_2", (1, 2)), ("3", (3,))):
        path = os.path.join(args.out, f"seed_study_nn_svh_d5_costs_{name}.json")
        if os.path.exists(path):
            continue
        cmd = ["build/bin/nkd_bench_svh", "--scenes", args.scenes, "--costs-only", "--model", model_path(models[0])]
        if len(models) > 1:
            cmd += ["--model2", model_path(models[1])]
        subprocess.run(cmd + ["--json", path], check=True, cwd=ROOT)


def spread(values):
    return (max(values) - min(values)) / statistics.mean(values)


def report(args):
    runs = {"1_2": json.load(open(os.path.join(args.out, "seed_study_nn_svh_d5_costs_1_2.json"))),
            "3": json.load(open(os.path.join(args.out, "seed_study_nn_svh_d5_costs_3.json")))}
    where = {1: ("1_2", "hyb_svh_nocheck"), 2: ("1_2", "hyb2_svh_nocheck"), 3: ("3", "hyb_svh_nocheck")}
    scenes = [s["scene"] for s in runs["1_2"]["scenes"]]
    final = {seed: [] for seed in where}
    for i in range(len(scenes)):
        for seed, (run, tree) in where.items():
            s = runs[run]["scenes"][i]
            final[seed].append(s["hybrids"][tree]["surface_cost"] / s["surface_cost"]["svh"])
    test = {}
    for seed in where:
        side = json.load(open(model_path(seed) + ".json"))
        test[seed] = side["validation"][-1]["ratio"]
    means = {seed: statistics.mean(v) for seed, v in final.items()}
    per_scene = [spread([final[seed][i] for seed in where]) for i in range(len(scenes))]
    summary = {"seeds": list(where), "test_cost_over_greedy_top": test, "test_cost_spread": spread(list(test.values())),
               "mean_final_over_svh": means, "mean_final_spread": spread(list(means.values())),
               "largest_scene_spread": max(per_scene), "largest_scene": scenes[per_scene.index(max(per_scene))]}
    json.dump({"summary": summary, "scenes": scenes, "final_over_svh": final},
              open(os.path.join(args.out, "seed_study_nn_svh_d5.json"), "w"), indent=1)
    rows = [[s.replace(".glb", "")] + [f"{final[seed][i]:.4f}" for seed in where] + [f"{100 * per_scene[i]:.2f} %"]
            for i, s in enumerate(scenes)]
    rows.append(["mean"] + [f"{means[seed]:.4f}" for seed in where] + [f"{100 * summary['mean_final_spread']:.2f} %"])
    lines = ["# Seed spread of nn_svh_d5", "",
             "`build/venv/bin/python3 scripts/surface_seed_study.py`: the recipe of `models/nn_svh_d5.nkdm` (a "
             "fine-tune of nn_vvh_d5 on the surface weights) from seeds 1 (shipped), 2 and 3, data seed 1; from the "
             "same initial model the seeds vary the batch order only. Final cost: the unchecked surface hybrid's "
             "tree in the surface VVH over 100K surface queries, over the surface VVH over all points, 1M points "
             "per scene (`nkd_bench_svh --costs-only`).", ""]
    lines += md_table(["scene", "seed 1", "seed 2", "seed 3", "spread"], rows)
    lines += ["", f"Test cost over the greedy surface-VVH top: {', '.join(f'{test[s]:.4f}' for s in where)} (spread "
                  f"{100 * summary['test_cost_spread']:.2f} %). Mean final cost spread "
                  f"{100 * summary['mean_final_spread']:.2f} % (the issue's bound: 1 %); the largest per scene "
                  f"{100 * summary['largest_scene_spread']:.2f} % ({summary['largest_scene'].replace('.glb', '')}).",
              ""]
    open(os.path.join(args.out, "seed_study_nn_svh_d5.md"), "w").write("\n".join(lines))
    print("\n".join(lines))


def main():
    study_main(__doc__, measure, report)


if __name__ == "__main__":
    main()
