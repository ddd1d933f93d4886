#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""How much of a builder's cost on a synthetic set is the draw (issue 20, "test stability where
methods fail"): the same distribution drawn K times, every draw built by the greedy builder on all
points with each split search (fast, nkd build's default; binned; exact sweeps), by nkd build's
default (`--builder neural`: neural top, check on 8192 points) and by the neural top checked on
every point (the best pruning of the model's top; 5x a build, a reference, not a default).

One draw of a 1M-point Gaussian blob had the default at 1.058x the fast greedy build
(neural_synthetic.md). This study asks whether that is the hybrid or the draw.

    build/venv/bin/python3 scripts/draw_study.py [--points 1000000] [--draws 8] [--only blob,cube]
Writes docs/results/draw_study.{json,md}; scripts/plot_results.py draws draw_study.png.
"""
import json
import os
import statistics
import sys
import tempfile

import numpy as np

from common import md_table, nkd_build, study_parser
from failure_study import point_sets
from synthetic_results import clouds

BUILDERS = {
    "fast": ["--builder", "full"],
    "binned": ["--builder", "full", "--expansion", "binned"],
    "exact": ["--builder", "full", "--expansion", "exact"],
    "default": ["--builder", "neural"],
    "checked_all": ["--builder", "neural", "--depth", "5", "--check", "1000000000"],
}
# The distributions, by short name: the four of synthetic_results.py and two of failure_study.py.
SETS = {
    "cube": ("uniform cube", clouds),
    "blob": ("gaussian blob", clouds),
    "plane": ("plane", clouds),
    "teapot": ("teapot in a stadium", clouds),
    "clustered": ("clustered", point_sets),
    "power_law": ("power_law", point_sets),
}


def draw(name, n, seed):
    """Draw `seed` of the set `name`: its generator run with its own seed, the other sets dropped."""
    label, gen = SETS[name]
    if gen is point_sets:  # it also makes a 4M set; only the n-point ones are wanted here
        return np.asarray(point_sets(n, np.random.default_rng(seed))[label], dtype=np.float32)
    return gen(n, np.random.default_rng(seed))[label]


def run(a):
    rows = []
    names = a.only.split(",") if a.only else list(SETS)
    bad = [x for x in names if x not in SETS]
    if bad:
        sys.exit(f"draw_study: unknown set(s) {', '.join(bad)} (known: {', '.join(SETS)})")
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            for d in range(a.draws):
                path = os.path.join(tmp, f"{name}_{d}.npy")
                np.save(path, draw(name, a.points, 1000 + d))
                r = {"set": name, "draw": d, "seed": 1000 + d, "builders": {}}
                for b, flags in BUILDERS.items():
                    rep = nkd_build(a.nkd, ["--points-file", path, "--task", "nn"] + flags)
                    r["builders"][b] = {"cost": rep["final"]["cost"], "ms_build": rep["ms"]["build"],
                                        "command": rep["command"].replace(path, f"<{name} draw {d}>")}
                    if "neural" in rep:
                        r["builders"][b]["used"] = rep["neural"]["used"]
                    if rep["check"]["points"]:  # the check's own estimate: kept over greedy on its points
                        r["builders"][b]["estimate"] = rep["check"]["cost_kept"] / rep["check"]["cost_greedy"]
                rows.append(r)
                c = r["builders"]
                print(f"{name} draw {d}: " + ", ".join(f"{b} {c[b]['cost'] / c['fast']['cost']:.4f}"
                                                        for b in BUILDERS), file=sys.stderr, flush=True)
    return rows


def summary(rows):
    """Per set, over its draws: each builder's cost over the fast greedy build (mean, min, max, how
    many draws above 1.00 and 1.02), and the spread of each builder's own cost (max/min - 1)."""
    out = []
    for name in dict.fromkeys(r["set"] for r in rows):
        rs = [r for r in rows if r["set"] == name]
        s = {"set": name, "draws": len(rs), "builders": {}}
        for b in BUILDERS:
            ratio = [r["builders"][b]["cost"] / r["builders"]["fast"]["cost"] for r in rs]
            cost = [r["builders"][b]["cost"] for r in rs]
            s["builders"][b] = {"mean": statistics.mean(ratio), "min": min(ratio), "max": max(ratio),
                                "above_1.00": sum(x > 1.0 for x in ratio), "above_1.02": sum(x > 1.02 for x in ratio),
                                "cost_spread": max(cost) / min(cost) - 1,
                                "ms_median": statistics.median(r["builders"][b]["ms_build"] for r in rs)}
        out.append(s)
    return out


def findings(rows):
    """Lines counted from the runs: where each builder lands against the fast greedy build."""
    def ratios(b):
        return [(r["builders"][b]["cost"] / r["builders"]["fast"]["cost"], f"{r['set']} {r['draw']}") for r in rows]
    n, out = len(rows), []
    for b, what in (("checked_all", "The neural top checked on every point"), ("default", "nkd build's default"),
                    ("exact", "The greedy builder with exact sweeps"), ("binned", "The greedy builder, binned")):
        x = ratios(b)
        worst = max(x)
        out.append(f"- {what}: below the fast greedy build on {sum(v < 1 for v, _ in x)} of {n} draws, above "
                   f"1.02x on {sum(v > 1.02 for v, _ in x)}; {min(x)[0]:.4f}-{worst[0]:.4f}x (worst: {worst[1]}).")
    return out


def write_md(path, a, rows, summ):
    lines = ["# The draw against the builder", "",
             f"2-core shared VM (Debian 12), PoCL 3.1 CPU device, 2 threads. Command: "
             f"`build/venv/bin/python3 scripts/draw_study.py --points {a.points} --draws {a.draws}`. "
             "Each set is drawn with seeds 1000, 1001, ... (its generator as in synthetic_results.py or "
             "failure_study.py); every draw is built by: the greedy builder on all points with the fast split "
             "search (`--builder full`, the baseline of every other study), with binned and with exact sweeps "
             "(`--expansion binned|exact`); nkd build's default (`--builder neural`: the policy, the neural top, "
             "the check on 8192 points); the neural top (depth 5) checked on every point "
             "(`--depth 5 --check 1000000000`, the best pruning of the model's top). Ratios are final VVH costs "
             "over the fast greedy build of the same draw.",
             "", "## Findings", ""] + findings(rows) + ["", "## Over the draws", ""]
    head = ["set", "builder", "mean", "min", "max", "draws > 1.00", "draws > 1.02", "own cost spread",
            "build ms (median)"]
    body = []
    for s in summ:
        for b, v in s["builders"].items():
            body.append([s["set"], b, f"{v['mean']:.4f}", f"{v['min']:.4f}", f"{v['max']:.4f}",
                         f"{v['above_1.00']}/{s['draws']}", f"{v['above_1.02']}/{s['draws']}",
                         f"{100 * v['cost_spread']:.1f} %", f"{v['ms_median']:.0f}"])
    lines += md_table(head, body, "ll" + "r" * 7)
    lines += ["", "'own cost spread': the largest over the smallest final cost of that builder across the draws, "
              "minus 1 (normalised costs: each over its draw's root as one leaf).", "", "## Per draw", ""]
    head = ["set", "draw"] + [f"{b} / fast" for b in BUILDERS if b != "fast"] + ["default's check estimate"]
    body = [[r["set"], r["draw"]] + [f"{r['builders'][b]['cost'] / r['builders']['fast']['cost']:.4f}"
                                    for b in BUILDERS if b != "fast"]
            + [f"{r['builders']['default'].get('estimate', float('nan')):.4f}"] for r in rows]
    lines += md_table(head, body, "lr" + "r" * (len(head) - 2))
    lines += ["", "The check estimate: the tree the default's check kept over the greedy builder's, both on its 8192 "
              "points priced as the full set's (1.0000: the root pruned, the greedy builder on all points built)."]
    with open(path, "w") as o:
        o.write("\n".join(lines) + "\n")


def main():
    ap = study_parser(__doc__, scenes=False)
    ap.add_argument("--points", type=int, default=1000000)
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--only", default="", help="comma-separated sets (" + ", ".join(SETS) + ")")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args()
    rows = run(a)
    summ = summary(rows)
    doc = {"command": f"build/venv/bin/python3 scripts/draw_study.py --points {a.points} --draws {a.draws}",
           "points": a.points, "rows": rows, "summary": summ}
    with open(os.path.join(a.out, "draw_study.json"), "w") as o:
        json.dump(doc, o, indent=1)
    write_md(os.path.join(a.out, "draw_study.md"), a, rows, summ)
    if a.json:
        print(json.dumps(summ, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
