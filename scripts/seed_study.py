#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Seed spread of a shipped model's configuration (issue 20, item 4): the configuration trained
again from seeds 2 and 3 by the shipped model's own recipe (its phases and rates; the data seed
stays 1, so the seeds vary the initial parameters and the batch order), and every seed's model
scored as users get it: the test cost (the trainer's held-out clouds, from each run's sidecar) and
the final cost of `nkd build SCENE --builder neural --model M` (recursive inference, model alone:
`--check 0` for nn) on every shared scene, over the greedy builder on all primitives
(`--builder full`). Seed 1 is the shipped model itself.

The issue's rule: a configuration whose seeds differ by more than 1 % in mean final cost is not
stable enough to ship.

Runs go to docs/results/training/seeds/ (a run whose last phase's summary is there is not run
again; an interrupted one starts over); the report to docs/results/seed_study_<model>.{json,md}:

  python3 scripts/seed_study.py --model rt_sah_d4            # trains what is missing, then scores
  python3 scripts/seed_study.py --model rt_sah_d4 --report   # the report from the .json only
"""
import json
import os
import statistics
import subprocess
import sys

from common import ROOT, md_table, nkd_build, scene_files, study_parser

RUNS_DIR = os.path.join("docs", "results", "training", "seeds")

# Each shipped model's recipe as its sidecar's "phases" record it, one phase a dict: the step to
# reach, the rate (None: the config's) and how it starts ("new", "resume" the run's checkpoint, or
# "init" from the run's model with a fresh optimiser and step count: a fine-tune, logged apart).
RECIPES = {
    "rt_sah_d4": {"config": "trainer/configs/rt_sah_d4.json",
                  "phases": [{"steps": 1200, "lr": None, "start": "new"},
                             {"steps": 1300, "lr": 5e-4, "start": "resume"}]},
    # Its phases 1-2 (0-1700 at 2e-3, stopped by hand at 1546 and 1700) as one; the config now
    # holds the marginal count gradient its fine-tune (phases 4-5) introduced, so every phase here
    # uses it.
    "nn_vvh_d5": {"config": "trainer/configs/nn_vvh_d5.json",
                  "phases": [{"steps": 1700, "lr": None, "start": "new"},
                             {"steps": 2317, "lr": 5e-4, "start": "resume"},
                             {"steps": 900, "lr": 1e-3, "start": "init"},
                             {"steps": 1100, "lr": 3e-4, "start": "resume"}]},
    # A candidate, not shipped: rt_sah_d4's recipe with the small encoder (hist_bins 16, hidden
    # [16, 16]: 625 parameters per level against 2,145), every seed trained here.
    "rt_sah_d4_small": {"config": "trainer/configs/ablation/rt_sah_d4_small.json", "candidate": True,
                        "phases": [{"steps": 1200, "lr": None, "start": "new"},
                                   {"steps": 1300, "lr": 5e-4, "start": "resume"}]},
}
SEEDS = [2, 3]


def train(trainer, name, seed):
    """Trains `name` from `seed` by its recipe unless its model is there; returns the model path."""
    rec = RECIPES[name]
    base = os.path.join(RUNS_DIR, f"{name}_seed{seed}")
    model = base + ".nkdm"
    last = f"{base}.phase{len(rec['phases'])}.json"  # written when the recipe's last phase ends
    if os.path.exists(model) and os.path.exists(last) and os.path.getsize(last) > 0:
        return model
    os.makedirs(RUNS_DIR, exist_ok=True)
    stage = ""  # "" for the run, "_ft1", ... for each fine-tune (its own checkpoint and log)
    for k, ph in enumerate(rec["phases"]):
        cmd = [trainer, "--config", rec["config"], "--seed", str(seed), "--data-seed", "1", "--steps", str(ph["steps"])]
        if ph["start"] == "init":
            stage = f"_ft{k}"
            cmd += ["--init", model]
        elif ph["start"] == "resume":
            cmd += ["--resume", base + stage + ".nkdc"]
        if ph["lr"] is not None:
            cmd += ["--lr", str(ph["lr"])]
        cmd += ["--out", model, "--checkpoint", base + stage + ".nkdc", "--checkpoint-every", "100",
                "--log", base + stage + ".csv", "--json"]
        print(" ".join(cmd), file=sys.stderr, flush=True)
        with open(f"{base}.phase{k + 1}.json", "w") as summary:  # each phase's summary (its wall time)
            subprocess.run(cmd, check=True, stdout=summary)
    return model


def seed_models(trainer, name):
    """(seed, model path) per seed: seed 1 the shipped model, unless `name` is a candidate, whose
    seed 1 is trained here like the others."""
    if RECIPES[name].get("candidate"):
        return [(s, train(trainer, name, s)) for s in [1] + SEEDS]
    return [(1, os.path.join("models", name + ".nkdm"))] + [(s, train(trainer, name, s)) for s in SEEDS]


def train_minutes(name, seed, side):
    """Wall minutes of a run: the shipped model's from its sidecar's phases (those with a number),
    a seed run's from its phases' summaries."""
    if seed == 1 and not RECIPES[name].get("candidate"):
        return sum(float(p["wall_s"]) for p in side.get("phases", []) if isinstance(p.get("wall_s"), (int, float))) / 60
    base = os.path.join(RUNS_DIR, f"{name}_seed{seed}")
    return sum(json.load(open(f"{base}.phase{k + 1}.json"))["wall_s"]
               for k in range(len(RECIPES[name]["phases"]))) / 60


def score(a, model, task, depth, files, check=False):
    """Final cost per scene of the model alone (`--check 0` for nn) or, with `check`, of nkd build's
    default for nn (the model's top pruned on its check points); and, with `check`, the check's own
    estimate per scene (empty without)."""
    rows, estimate = {}, {}
    extra = ["--check", "0"] if task == "nn" and not check else []
    for f in files:
        r = nkd_build(a.nkd, [os.path.join(a.scenes, f), "--task", task, "--builder", "neural", "--model", model,
                              "--depth", depth, "--inference", "recursive"] + extra)
        rows[f] = r["final"]["cost"]
        if check:  # the check's own estimate: the kept tree over the greedy one, both on its points
            estimate[f] = r["check"]["cost_kept"] / r["check"]["cost_greedy"]
    return rows, estimate


def spread(values):
    return (max(values) - min(values)) / statistics.mean(values)


def scene_table(d, key, mean_key):
    """Rows per scene of each seed's final cost ratio under `key`, its spread, and the means."""
    seeds, body = d["seeds"], []
    for f in d["scenes"]:
        v = [s[key][f] for s in seeds]
        body.append([f + (" *" if f in d["held_out"] else "")] + [f"{x:.4f}" for x in v] + [f"{100 * spread(v):.2f} %"])
    means = [s[mean_key] for s in seeds]
    body.append(["**mean**"] + [f"**{x:.4f}**" for x in means] + [f"**{100 * spread(means):.2f} %**"])
    return body


def write_md(a, d):
    seeds = d["seeds"]
    names = [str(s["seed"]) for s in seeds]
    lines = [f"# Seed spread: {d['model']}", "",
             f"Generated by `python3 scripts/seed_study.py --model {d['model']}` (runs in {RUNS_DIR}/, each sidecar "
             "holds its commands). This 2-core VM, PoCL CPU device. " + (
                 "A candidate configuration, not shipped: every seed trained here by the same" if RECIPES[d["model"]].get("candidate")
                 else "Seed 1 is the shipped model; seeds 2 and 3 are the same configuration and") + " recipe (" + ", ".join(
                 ("a fine-tune from it " if ph["start"] == "init" else "") + f"to step {ph['steps']}" +
                 (f" at lr {ph['lr']}" if ph["lr"] else " at the config's rate")
                 for ph in RECIPES[d["model"]]["phases"]) + "), data seed 1.", "",
             "Final cost: `nkd build SCENE --builder neural --model M` (recursive inference, model alone) over the "
             "greedy builder on all primitives (`--builder full`); held-out scenes marked *.", ""]
    head = ["scene"] + [f"seed {n}" for n in names] + ["spread"]
    body = scene_table(d, "final_ratio", "mean_final_ratio")
    tests = [s["test_ratio"] for s in seeds]
    body.append(["test cost (trainer's held-out clouds, over the greedy top)"] + [f"{x:.4f}" for x in tests] +
                [f"{100 * spread(tests):.2f} %"])
    body.append(["training minutes (this VM" + ("" if RECIPES[d["model"]].get("candidate") else
                                             "; seed 1: its sidecar's machine") + ")"] +
                [f"{s['train_minutes']:.1f}" for s in seeds] + [""])
    lines += ["Model alone:", ""] + md_table(head, body)
    checked = "final_ratio_checked" in seeds[0]
    if checked:
        lines += ["", "Checked (`nkd build`'s default for nn: the model's top pruned on its check points):", ""]
        lines += md_table(head, scene_table(d, "final_ratio_checked", "mean_final_ratio_checked"))
        lines += ["", "The check's own estimate of the same trees: the kept top over the greedy builder's, both "
                  "populated and expanded on the check's points (nkd build's `check.cost_kept / check.cost_greedy`). "
                  "Where it is below 1 and the checked final cost above, the check's points did not predict the "
                  "tree on all points:", ""]
        lines += md_table(head, scene_table(d, "check_estimate", "mean_check_estimate"))
    sp = d["mean_final_spread"]
    lines += ["", f"Spread of the mean final cost over the seeds, model alone: {100 * sp:.2f} % "
              f"({'within' if sp <= 0.01 else 'above'} the issue's 1 %)" +
              (f"; checked: {100 * d['mean_final_spread_checked']:.2f} %" if checked else "") +
              f". Of the test cost: {100 * spread(tests):.2f} %. Worst scene spread (model alone): "
              f"{d['worst_scene']} ({100 * d['worst_scene_spread']:.2f} %)."]
    with open(os.path.join(a.out, f"seed_study_{d['model']}.md"), "w") as o:
        o.write("\n".join(lines) + "\n")


def main():
    ap = study_parser(__doc__)
    ap.add_argument("--model", default="rt_sah_d4", choices=sorted(RECIPES))
    ap.add_argument("--trainer", default="build/bin/nkd-train")
    ap.add_argument("--report", action="store_true", help="the report from the existing .json only")
    a = ap.parse_args()
    os.chdir(ROOT)
    out_json = os.path.join(a.out, f"seed_study_{a.model}.json")
    if a.report:
        write_md(a, json.load(open(out_json)))
        return 0
    models = seed_models(a.trainer, a.model)
    meta = json.load(open(models[0][1] + ".json"))
    task, depth = meta["config"]["task"], str(meta["config"]["model"]["depth"])
    files = scene_files(a.scenes)
    full = {f: nkd_build(a.nkd, [os.path.join(a.scenes, f), "--task", task, "--builder", "full"])["final"]["cost"]
            for f in files}
    seeds = []
    for seed, path in models:
        side = json.load(open(path + ".json"))
        cost, _ = score(a, path, task, depth, files)
        ratio = {f: cost[f] / full[f] for f in files}
        seeds.append({"seed": seed, "model": path, "test_ratio": side["validation"][-1]["ratio"],
                      "final_cost": cost, "final_ratio": ratio, "mean_final_ratio": statistics.mean(ratio.values()),
                      "train_minutes": train_minutes(a.model, seed, side)})
        if task == "nn":
            checked, estimate = score(a, path, task, depth, files, check=True)
            seeds[-1]["final_ratio_checked"] = {f: checked[f] / full[f] for f in files}
            seeds[-1]["check_estimate"] = estimate
            seeds[-1]["mean_check_estimate"] = statistics.mean(estimate.values())
            seeds[-1]["mean_final_ratio_checked"] = statistics.mean(seeds[-1]["final_ratio_checked"].values())
        print(f"seed {seed}: mean final {seeds[-1]['mean_final_ratio']:.4f}, test {seeds[-1]['test_ratio']:.4f}",
              file=sys.stderr, flush=True)
    means = [s["mean_final_ratio"] for s in seeds]
    per_scene = {f: spread([s["final_ratio"][f] for s in seeds]) for f in files}
    worst = max(per_scene, key=per_scene.get)
    d = {"model": a.model, "task": task, "depth": int(depth), "scenes": files,
         "held_out": meta["config"].get("test_scenes", []), "full_cost": full, "seeds": seeds,
         "mean_final_spread": spread(means), "scene_spread": per_scene,
         "worst_scene": worst, "worst_scene_spread": per_scene[worst]}
    if task == "nn":
        d["mean_final_spread_checked"] = spread([s["mean_final_ratio_checked"] for s in seeds])
    json.dump(d, open(out_json, "w"), indent=1)
    write_md(a, d)
    return 0


if __name__ == "__main__":
    sys.exit(main())
