#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Capacity ablation (issue 4, "model no more than a scene needs"): encoders from 8-bin / 8-wide to
the paper's per-point 128-wide architecture, trained alike (trainer/configs/ablation/capacity_*.json:
VVH, depth 3, batch 16, 2,000 steps, 3 training scenes, koala held out), then per model: parameters,
training wall time, the held-out test cost against the greedy top tree (the trainer's last
validation), the inference time of a top tree (median of 5 `nkd build` runs, program build
excluded) and the final-tree cost on koala (populated with 200K points, expanded).

    python3 scripts/capacity_ablation.py [--train] [--only NAME]

--train (re)trains the models into build/ablation/ (0.5-2 min each for the compact ones here);
"paper" takes minutes per step, so it is trained with --only paper --train --paper-minutes 32
(a time budget; --paper-steps N for a step count) and reported as such. Without --train the
existing models are measured. Writes
docs/results/capacity_ablation.{json,md}; scripts/plot_results.py draws capacity_ablation.png."""
import argparse
import json
import os
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "build", "bin")
OUT = os.path.join(ROOT, "build", "ablation")
RESULTS = os.path.join(ROOT, "docs", "results")
VARIANTS = ["tiny", "small", "compact", "large", "paper"]
SCENE = os.path.join(ROOT, "data", "koala_scan.glb")


def parameter_count(enc):
    """EncoderConfig::parameter_count (host/src/neural/config.cpp): one level's encoder."""
    p, width = 0, 1
    if enc["arch"] == "paper":
        for w in enc["point_widths"]:
            p, width = p + width * w + w, w
    else:
        width = enc["hist_bins"]
    for w in enc["hidden"]:
        p, width = p + width * w + w, w
    return p + width + 1


def run_json(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stderr}")
    return json.loads(r.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", action="store_true")
    ap.add_argument("--only", default="")
    ap.add_argument("--paper-steps", type=int, default=0, help="train 'paper' for this many steps instead")
    ap.add_argument("--paper-minutes", type=float, default=0, help="stop training 'paper' after this many minutes")
    a = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    rows = []
    for name in VARIANTS:
        if a.only and name != a.only:
            continue
        cfg = os.path.join(ROOT, "trainer", "configs", "ablation", f"capacity_{name}.json")
        model = os.path.join(OUT, f"capacity_{name}.nkdm")
        if a.train or not os.path.exists(model):
            print(f"training {name}", file=sys.stderr)
            extra = ["--steps", str(a.paper_steps)] if name == "paper" and a.paper_steps else []
            if name == "paper" and a.paper_minutes:
                extra += ["--max-minutes", str(a.paper_minutes)]
            run_json([os.path.join(BIN, "nkd-train"), "--config", cfg, "--out", model, "--quiet", "--json"] + extra)
        side = json.load(open(model + ".json"))
        enc = side["config"]["model"]["encoder"]
        depth = side["config"]["model"]["depth"]
        infer, final = [], None
        for _ in range(5):
            j = run_json([os.path.join(BIN, "nkd"), "build", SCENE, "--task", "nn", "--builder", "neural", "--model",
                          model, "--depth", str(depth), "--points", "200000", "--check", "0", "--json"])
            infer.append(j["neural"]["ms_inference"])
            final = j["final"]["cost"]
        g = run_json([os.path.join(BIN, "nkd"), "build", SCENE, "--task", "nn", "--builder", "greedy", "--depth",
                      str(depth), "--points", "200000", "--json"])
        last = side["validation"][-1]
        rows.append({
            "name": name, "encoder": enc, "depth": depth, "parameters": parameter_count(enc) * depth,
            "steps": side["steps"], "train_wall_s": side["wall_s"],
            "test_cost_ratio": last["ratio"], "test_cost": last["neural"], "test_cost_greedy": last["greedy"],
            "test_cost_ratio_200": next((v["ratio"] for v in side["validation"] if v["step"] == 200), None),
            "ms_inference": statistics.median(infer), "final_cost": final, "final_cost_greedy_top": g["final"]["cost"],
        })
    if a.only:  # keep the other rows of an earlier run
        old = os.path.join(RESULTS, "capacity_ablation.json")
        if os.path.exists(old):
            keep = [r for r in json.load(open(old))["rows"] if r["name"] != a.only]
            rows = sorted(keep + rows, key=lambda r: VARIANTS.index(r["name"]))
    with open(os.path.join(RESULTS, "capacity_ablation.json"), "w") as f:
        json.dump({"scene": "data/koala_scan.glb", "rows": rows}, f, indent=1)
    most = max(r["steps"] for r in rows)
    lines = ["# Capacity ablation", "",
             "`python3 scripts/capacity_ablation.py [--train]` (this 2-core VM, PoCL CPU). Every encoder trained alike",
             "(trainer/configs/ablation/capacity_*.json): VVH, depth 3, batch 16, lr 2e-3, marginal count gradient, 3",
             f"training scenes, up to {most:,} steps; test = the held-out koala's clouds. 'paper' is stopped by a time",
             "budget (`--only paper --train --paper-minutes N`). Cost ratio: neural top / greedy top on the test clouds,",
             "from the trainer's validation (every 200 steps and at the last step; between evaluations it moves by about",
             "0.02, so differences below that are noise). Inference: the depth-3 top tree (recursive, nkd's default),",
             "median of 5 runs. Final: koala, 200K points, expanded (the model's top alone, --check 0).", "",
             "| encoder | parameters (all levels) | steps | train s | s per step | test cost / greedy, step 200 | "
             "test cost / greedy, last step | inference ms | final cost / greedy top |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        e = r["encoder"]
        desc = (f"compact H={e['hist_bins']}, hidden {e['hidden']}" if e["arch"] == "compact"
                else f"paper: per-point {e['point_widths']}, hidden {e['hidden']}")
        at200 = r.get("test_cost_ratio_200")
        lines.append(f"| {r['name']} ({desc}) | {r['parameters']:,} | {r['steps']} | {r['train_wall_s']:.0f} | "
                     f"{r['train_wall_s'] / r['steps']:.2f} | {'%.4f' % at200 if at200 else '-'} | {r['test_cost_ratio']:.4f} "
                     f"| {r['ms_inference']:.2f} | {r['final_cost'] / r['final_cost_greedy_top']:.4f} |")
    full = [r["train_wall_s"] / 60 for r in rows if r["steps"] == most]
    for r in rows:
        if r["steps"] < most:
            lines.append(f"\n{r['name']}: {r['steps']} steps in {r['train_wall_s'] / 60:.0f} min ({r['train_wall_s'] / r['steps']:.1f} s "
                         f"per step here, validation included) against {most:,} in {min(full):.1f}-{max(full):.1f} min for "
                         "the others: compare it at "
                         "step 200 (the column for equal steps); its last-step cost is that of a model this CPU trains in "
                         f"{r['train_wall_s'] / 60:.0f} minutes, not of the architecture's capacity at convergence; its "
                         "parameter count and inference time are what it would cost.")
    with open(os.path.join(RESULTS, "capacity_ablation.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
