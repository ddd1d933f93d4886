#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Training stability (issue 19, item 5's training half): one configuration from 3 seeds and 3
learning rates, without and with the trainer's guards (gradient clipping, a cosine rate schedule,
the best parameters on a validation split of the training nodes), and the depth-6 SAH run that
drifted, rerun with the guards.

Every run is `nkd-train` on a config in trainer/configs/stability/; its log and sidecar go to
docs/results/training/stability/ (a run whose sidecar is there is not run again, so an interrupted
study continues where it stopped). The report, docs/results/training_stability.{json,md}, and the
chart training_stability.png come from those files alone:

  build/venv/bin/python3 scripts/training_stability.py            # runs what is missing, then reports
  build/venv/bin/python3 scripts/training_stability.py --report   # the report and chart only
"""
import argparse, json, os, statistics, subprocess, sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
RUNS_DIR = os.path.join(ROOT, "docs", "results", "training", "stability")
RESULTS = os.path.join(ROOT, "docs", "results")

# The matrix: SAH depth 3 with context inputs (the rt encoder, 0.3 s a step here), 500 steps.
MATRIX_CONFIG = "trainer/configs/stability/sah_d3.json"
SEEDS = [1, 2, 3]
RATES = [5e-4, 2e-3, 8e-3]
# Guards. The clip is about 2x the median gradient norm of the unguarded runs at 2e-3 (the depth-3
# ablation run's median is 0.011); the validation split holds 15 % of the training nodes.
GUARDS_D3 = ["--clip", "0.025", "--lr-schedule", "cosine", "--val-fraction", "0.15"]
# The drifting run: depth-6 SAH, batch 16 (its shipped log: test cost 1.041x the greedy top at step
# 200, 1.093x at 500). Its median gradient norm was 0.0018 with spikes to 0.57; clip at 0.005.
DRIFT_CONFIG = "trainer/configs/stability/sah_d6.json"
GUARDS_D6 = ["--clip", "0.005", "--lr-schedule", "cosine", "--val-fraction", "0.15"]
DRIFT_REFERENCE = "models/rt_sah_d6.nkdm.json"  # the unguarded run (its phase 1 is seed 1 at 2e-3)


def runs():
    """(name, config, extra flags, group) of every run of the study."""
    out = []
    for guarded in (False, True):
        for lr in RATES:
            for seed in SEEDS:
                name = f"sah_d3_lr{lr:g}_seed{seed}" + ("_guarded" if guarded else "")
                extra = ["--lr", f"{lr:g}", "--seed", str(seed), "--data-seed", "1"] + (GUARDS_D3 if guarded else [])
                out.append((name, MATRIX_CONFIG, extra, "guarded" if guarded else "plain"))
    out.insert(9, ("sah_d6_seed1_guarded", DRIFT_CONFIG, ["--seed", "1", "--data-seed", "1"] + GUARDS_D6, "drift"))
    # The drifting run again without guards (evaluated every 50 steps, this code), and with the clip
    # alone (no schedule, no validation split: every training node), to tell the guards apart.
    out.append(("sah_d6_seed1_plain", DRIFT_CONFIG, ["--seed", "1", "--data-seed", "1"], "drift"))
    out.append(("sah_d6_seed1_clip", DRIFT_CONFIG, ["--seed", "1", "--data-seed", "1"] + GUARDS_D6[:2], "drift"))
    return out


def train(nkd_train, name, config, extra):
    js = os.path.join(RUNS_DIR, name + ".json")
    if os.path.exists(js):
        return
    cmd = [nkd_train, "--config", config, "--quiet", "--json", "--log", os.path.join(RUNS_DIR, name + ".csv")] + extra
    print(" ".join(cmd), flush=True)
    r = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    if r.returncode != 0:
        # A run that fails (a non-finite loss is an error in nkd-train) is a result, not a crash.
        doc = {"command": " ".join(cmd), "failed": True, "exit": r.returncode}
    else:
        doc = json.loads(r.stdout)
    tmp = js + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(tmp, js)


def summarise(doc):
    """End, best and kept test cost (ratio to the greedy top), and how far the run drifted from its best."""
    if doc.get("failed"):
        return {"failed": True}
    v = doc["validation"]
    best = min(v, key=lambda x: x["ratio"])
    g = doc.get("guards", {})
    kept_step = g.get("model_step", v[-1]["step"])
    kept = next((x for x in v if x["step"] == kept_step), v[-1])
    return {"end": v[-1]["ratio"], "best": best["ratio"], "best_step": best["step"], "kept": kept["ratio"],
            "kept_step": kept_step, "drift": v[-1]["ratio"] - best["ratio"], "steps": doc["steps"],
            "wall_min": doc["wall_s"] / 60, "clipped_steps": g.get("clipped_steps", 0),
            "curve": [(x["step"], x["ratio"], x.get("val_ratio")) for x in v]}


def spread(xs):
    return {"mean": statistics.mean(xs), "min": min(xs), "max": max(xs),
            "spread_pct": 100 * (max(xs) - min(xs)) / statistics.mean(xs)}


def report():
    rows = {}
    for name, config, extra, group in runs():
        js = os.path.join(RUNS_DIR, name + ".json")
        if os.path.exists(js):
            rows[name] = dict(summarise(json.load(open(js))), group=group, command_flags=" ".join(extra))
    cells = []
    for guarded in (False, True):
        for lr in RATES:
            names = [f"sah_d3_lr{lr:g}_seed{s}" + ("_guarded" if guarded else "") for s in SEEDS]
            got = [rows[n] for n in names if n in rows and not rows[n].get("failed")]
            failed = sum(1 for n in names if rows.get(n, {}).get("failed"))
            if not got:
                continue
            cells.append({"guarded": guarded, "lr": lr, "runs": len(got), "failed": failed,
                          "kept": spread([r["kept"] for r in got]), "end": spread([r["end"] for r in got]),
                          "best": spread([r["best"] for r in got]), "drift_max": max(r["drift"] for r in got),
                          "wall_min": statistics.mean(r["wall_min"] for r in got)})
    ref = json.load(open(os.path.join(ROOT, DRIFT_REFERENCE)))
    ref_curve = [(x["step"], x["ratio"]) for x in ref["validation"] if x["step"] <= 500]
    doc = {"matrix_config": MATRIX_CONFIG, "guards_d3": GUARDS_D3, "drift_config": DRIFT_CONFIG, "guards_d6": GUARDS_D6,
           "seeds": SEEDS, "rates": RATES, "runs": rows, "cells": cells,
           "drift_reference": {"file": DRIFT_REFERENCE, "curve": ref_curve}}
    with open(os.path.join(RESULTS, "training_stability.json"), "w") as f:
        json.dump(doc, f, indent=1)
    write_md(doc)
    print(os.path.join(RESULTS, "training_stability.md"))


def write_md(doc):
    out = os.path.join(RESULTS, "training_stability.md")
    L = ["# Training stability: seeds, learning rates and guards", "",
         "Generated by `build/venv/bin/python3 scripts/training_stability.py` from the runs in "
         "docs/results/training/stability/ (each sidecar holds its command). This 2-core VM, PoCL 3.1 CPU device.", "",
         "Test cost: the trainer's held-out test clouds (every scene's whole-scene cloud and every node cloud of the 3 "
         "held-out scenes), the recursive tree's mean normalised cost over the greedy top tree's at the same depth "
         "(below 1: the model beats the greedy builder). *Kept*: the parameters the run writes as its model, the last "
         "step's without guards, the best evaluation on the validation split with them. *Drift*: the end's test cost "
         "minus the run's best. The data seed is 1 for every run, so the seeds vary the initial parameters and the "
         "batch order, and every run is scored on the same test clouds.", "",
         f"Matrix: `{doc['matrix_config']}` (SAH depth 3, context inputs, batch 64, 500 steps, evaluated every 50). "
         f"Guards: `{' '.join(doc['guards_d3'])}`; the validation split takes 15 % of the training nodes away from "
         "training.", "",
         "| guards | lr | runs (failed) | kept: mean | min-max | spread | end: mean | best: mean | worst drift | min per run |",
         "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|"]
    for c in doc["cells"]:
        k = c["kept"]
        L.append(f"| {'on' if c['guarded'] else 'off'} | {c['lr']:g} | {c['runs']} ({c['failed']}) | {k['mean']:.4f} | "
                 f"{k['min']:.4f}-{k['max']:.4f} | {k['spread_pct']:.2f} % | {c['end']['mean']:.4f} | "
                 f"{c['best']['mean']:.4f} | {c['drift_max']:+.4f} | {c['wall_min']:.1f} |")
    L += ["", "Per run:", "", "| run | kept (step) | end | best (step) | drift | clipped steps |", "|---|---|---:|---|---:|---:|"]
    for name, r in doc["runs"].items():
        if r.get("failed"):
            L.append(f"| {name} | failed | | | | |")
            continue
        L.append(f"| {name} | {r['kept']:.4f} ({r['kept_step']}) | {r['end']:.4f} | {r['best']:.4f} ({r['best_step']}) | "
                 f"{r['drift']:+.4f} | {r['clipped_steps']} |")
    L += ["", f"## The drifting run: SAH depth 6 (`{doc['drift_config']}`, batch 16, seed 1, 2e-3, 500 steps)", "",
          "The shipped model's first phase (`" + doc["drift_reference"]["file"] + "`, an earlier build of this code, "
          "evaluated every 100 steps): test cost " + ", ".join(f"{s}: {r:.3f}" for s, r in doc["drift_reference"]["curve"])
          + ".", "", "| run | flags | test cost at 100 / 200 / 300 / 400 / 500 | kept (step) | best (step) | drift | clipped steps |",
          "|---|---|---|---|---|---:|---:|"]
    for name in ("sah_d6_seed1_plain", "sah_d6_seed1_clip", "sah_d6_seed1_guarded"):
        r = doc["runs"].get(name)
        if not r or r.get("failed"):
            continue
        at = {s: x for s, x, _ in r["curve"]}
        L.append(f"| {name} | `{r['command_flags']}` | " + " / ".join(f"{at[s]:.3f}" if s in at else "-" for s in range(100, 501, 100))
                 + f" | {r['kept']:.4f} ({r['kept_step']}) | {r['best']:.4f} ({r['best_step']}) | {r['drift']:+.4f} | "
                 f"{r['clipped_steps']} of {r['steps']} |")
    with open(out, "w") as f:
        f.write("\n".join(L) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--report", action="store_true", help="write the report from the runs there, run nothing")
    ap.add_argument("--nkd-train", default=os.path.join(ROOT, "build", "bin", "nkd-train"))
    a = ap.parse_args()
    os.makedirs(RUNS_DIR, exist_ok=True)
    if not a.report:
        for name, config, extra, _ in runs():
            train(a.nkd_train, name, config, extra)
    report()


if __name__ == "__main__":
    sys.exit(main())
