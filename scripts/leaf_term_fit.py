#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""The expansion-aware leaf term (issue 20 item 1, option b): what a top leaf's greedy expansion
costs, fitted on the shared scenes, and how well each leaf term predicts the final tree.

Data: `nkd build --json` reports every top leaf's count, cell, tight box and expanded cost
(`final_split.leaves`). Tops: the greedy, binned and neural (--check 0) builders at depth 3 and 5
(neural: 5), 200K and 1M points per scene, expanded by the default fast VVH expansion (bucket 16).
Fit (leaf_term.h): C(N, B, T) = min(ci N, a ct + P(T)/P(B) g), ln g linear in ln N, ln(t_max/r),
ln(t_min/t_max), ln(t_mid/t_max); least squares on ln C over the non-empty leaves.
Checks, leaving each scene out of the fit in turn: the predicted final cost (the top's inner
nodes plus the leaf term of its leaves) against the final cost, and the pairs of tops (same scene,
same points) that each leaf term ranks as the final costs do, beside Eq. 4's ci N.

  build/venv/bin/python3 scripts/leaf_term_fit.py            # runs the builds, fits, reports
  build/venv/bin/python3 scripts/leaf_term_fit.py --report   # from the committed run files
Writes docs/results/leaf_term.{json,md} and prints the constants of LeafTerm::fitted_vvh() (the
code holds them rounded to 3 decimals, the values every run in the report used).

--task rt fits the SAH term (LeafTerm::fitted_sah, leaf_term_rt.{json,md}) the same way on the rt
trees: each scene's own triangles, the top leaves' tight boxes their triangles clipped to the cell,
P the surface area, no radius (so no ln(t_max / r) regressor, b2 = 0) and the shape ratios floored
at 1e-3 (flat cells); tops: the greedy builder at depth 3-5, the binned one at 4, the shipped
models rt_sah_d4 and rt_sah_d6, expanded by the exact SAH builder.

The oracle part: per scene (1M points), the exact optimum at depth 4 over the oracle's candidates
with complete tops (`nkd build SCENE --task nn --builder oracle --depth 4 --complete --leaf-term
linear|expansion`), expanded; final cost against the greedy builder on all points (--builder
full) and the greedy top of the same depth (run file leaf_term_oracle.json).
"""
import itertools
import json
import math
import os
import sys

import numpy as np
from scipy.optimize import least_squares

from common import ROOT, md_table, nkd_build, scene_files, study_parser

ORACLE_RUNS = {"oracle_linear": ["--builder", "oracle", "--depth", 4, "--complete", "--leaf-term", "linear"],
               "oracle_expansion": ["--builder", "oracle", "--depth", 4, "--complete", "--leaf-term", "expansion"],
               "full": ["--builder", "full"], "greedy_d4": ["--builder", "greedy", "--depth", 4]}
# Per task: the tops fitted on (builder, depth, extra flags) and the point counts (None: the scene's
# own triangles), the files, and whether the measure is the surface area.
TASKS = {
    "nn": {"configs": [(b, d, ["--check", 0] if b == "neural" else []) for b in ("greedy", "binned", "neural")
                       for d in (3, 5) if not (b == "neural" and d == 3)],
           "points": [200000, 1000000], "stem": "leaf_term", "fitted": "fitted_vvh",
           "scale": "1M points, fast expansion", "doc": 1},
    "rt": {"configs": [("greedy", 3, []), ("greedy", 4, []), ("greedy", 5, []), ("binned", 4, []),
                       ("neural", 4, ["--model", "models/rt_sah_d4.nkdm"]),
                       ("neural", 6, ["--model", "models/rt_sah_d6.nkdm"])],
           "points": [None], "stem": "leaf_term_rt", "fitted": "fitted_sah",
           "scale": "the scene's triangles, exact SAH expansion", "doc": 3},
}
FLOOR = 1e-3  # the area term's shape ratios, floored (leaf_term.h)


def run_record(j):
    """What the fit reads of one `nkd build --json` report: the cost parameters, the top's inner
    and Eq. 4 costs, the final cost, and each non-empty top leaf's count, weight, expanded cost,
    cell and tight box."""
    fs = j["final_split"]
    n = j["primitives"]
    boxes = np.array([l["box"] for l in fs["leaves"]])
    ext = (boxes[:, 3:].max(0) - boxes[:, :3].min(0)).max()
    return {"points": n, "radius_world": j["cost"].get("radius", 0.0) * ext, "ct": j["cost"]["ct"], "ci": j["cost"]["ci"],
            "inner": fs["top_inner"] * n, "eq4": (fs["top_inner"] + fs["top_leaves_as_leaves"]) * n,
            "final": j["final"]["cost_abs"],
            "leaves": [[l["count"], l["weight"], l["cost"]] + l["box"] + l["tight"] for l in fs["leaves"] if l["count"] > 0]}


def collect(args):
    task, runs = TASKS[args.task], []
    for f in scene_files(args.scenes):
        for pts in task["points"]:
            for b, d, extra in task["configs"]:
                size = ["--points", pts] if pts else []
                j = nkd_build(args.nkd, [os.path.join(args.scenes, f), "--task", args.task, "--builder", b, "--depth",
                                         d] + size + extra)
                runs.append({"scene": f, "builder": b, "depth": d, **run_record(j)})
                print(f, pts, b, d, "final %.4g" % runs[-1]["final"], flush=True)
    return {"command": " ".join(sys.argv), "runs": runs}


def collect_oracle(args):
    rows = []
    for f in scene_files(args.scenes):
        row = {"scene": f}
        for name, flags in ORACLE_RUNS.items():
            j = nkd_build(args.nkd, [os.path.join(args.scenes, f), "--task", args.task] + flags)
            row[name] = {"final": j["final"]["cost_abs"], "ms_top": j["ms"]["top"], "command": j["command"]}
        print(f, {k: round(v["final"], 4) for k, v in row.items() if k != "scene"}, flush=True)
        rows.append(row)
    return {"command": " ".join(sys.argv), "scenes": rows}


def oracle_lines(data, scale):
    rows, ratio = [], {k: [] for k in ("greedy_d4", "oracle_linear", "oracle_expansion")}
    for r in data["scenes"]:
        full = r["full"]["final"]
        for k in ratio:
            ratio[k].append(r[k]["final"] / full)
        rows.append([r["scene"]] + ["%.3f" % (r[k]["final"] / full) for k in ratio] +
                    ["%.3f" % (r["oracle_expansion"]["final"] / r["oracle_linear"]["final"]),
                     "%.0f / %.0f" % (r["oracle_linear"]["ms_top"] / 1e3, r["oracle_expansion"]["ms_top"] / 1e3)])
    mean = {k: sum(v) / len(v) for k, v in ratio.items()}
    worst = {k: max(v) for k, v in ratio.items()}
    rows.append(["**mean**"] + ["%.3f" % mean[k] for k in ratio] + ["", ""])
    rows.append(["**worst**"] + ["%.3f" % worst[k] for k in ratio] + ["", ""])
    lines = ["", "## The exact optimum of each leaf term", "",
             "Final cost (" + scale + ") over the greedy builder's on all primitives; the oracle at depth 4 "
             "with complete tops, each term's exact minimum over its candidates (the fit is in-sample here: it was "
             "fitted on these scenes' trees). Oracle seconds: linear / expansion term.", ""]
    lines += md_table(["scene", "greedy top d4", "oracle, ci N", "oracle, expansion term", "expansion / ci N",
                       "oracle s"], rows)
    better = sum(1 for r in data["scenes"] if r["oracle_expansion"]["final"] < r["oracle_linear"]["final"])
    n = len(data["scenes"])
    # The means without the scene where the expansion term gains most (is one scene all of it?).
    gain = [(r["oracle_expansion"]["final"] / r["oracle_linear"]["final"], i) for i, r in enumerate(data["scenes"])]
    k = min(gain)[1]
    rest = {key: sum(v for i, v in enumerate(ratio[key]) if i != k) / (n - 1) for key in ratio}
    lines += ["", "The exact optimum of Eq. 4 (ci N) expands to %.3fx the greedy builder on average (worst %.3f), "
              "%s the greedy top's %.3fx: minimising Eq. 4 exactly buys little. The optimum under the "
              "expansion term expands to %.3fx (worst %.3f), better than Eq. 4's optimum on %d of %d scenes; without "
              "%s, where it gains most, the means are %.3f (ci N) and %.3f (expansion term). Its errors per leaf (a "
              "factor %s rms) are what an exact optimiser finds and exploits."
              % (mean["oracle_linear"], worst["oracle_linear"],
                 "below" if mean["oracle_linear"] < mean["greedy_d4"] else "not below", mean["greedy_d4"],
                 mean["oracle_expansion"], worst["oracle_expansion"], better, n, data["scenes"][k]["scene"],
                 rest["oracle_linear"], rest["oracle_expansion"], "%.2f")]
    return lines, {"mean": mean, "worst": worst, "expansion_better": better}


def features(run):
    """Per leaf: n, w, C, rho = P(T)/P(B), and the 4 regressors of ln g (leaf_term.h: the VVH measure
    grows the boxes by r; the area measure has no r, so no ln(t_max / r), and floors its shape ratios)."""
    L = np.array(run["leaves"], float)
    r = run["radius_world"]
    n, w, c = L[:, 0], L[:, 1], L[:, 2]
    eb = np.maximum(L[:, 6:9] - L[:, 3:6], 0) + 2 * r
    et = np.sort(np.maximum(L[:, 12:15] - L[:, 9:12], 0) + 2 * r, axis=1)
    if r > 0:
        rho = np.minimum(et.prod(1) / eb.prod(1), 1.0)
        X = np.column_stack([np.log(n), np.log(et[:, 2] / r), np.log(et[:, 0] / et[:, 2]),
                             np.log(et[:, 1] / et[:, 2])])
        return n, w, c, rho, X
    area = lambda e: e[:, 0] * e[:, 1] + e[:, 1] * e[:, 2] + e[:, 2] * e[:, 0]
    rho = np.minimum(area(et) / area(eb), 1.0)
    s = np.maximum(et, FLOOR * et[:, 2:3])
    X = np.column_stack([np.log(n), np.zeros(len(n)), np.log(s[:, 0] / s[:, 2]), np.log(s[:, 1] / s[:, 2])])
    return n, w, c, rho, X


def predict(theta, run, rho, n, X):
    a, b = math.exp(theta[0]), theta[1:]
    g = np.exp(b[0] + X @ b[1:])
    return np.minimum(run["ci"] * n, a * run["ct"] + rho * g)


def fit(runs):
    """theta = (ln a, b0..b4) by least squares on ln C; the area term (no radius) has no
    ln(t_max / r) regressor, so b2 is held at 0."""
    parts = [(r,) + features(r) for r in runs]
    free = [0, 1, 2, 4, 5] if runs[0]["radius_world"] == 0 else list(range(6))

    def full(x):
        theta = np.zeros(6)
        theta[free] = x
        return theta

    def resid(x):
        theta = full(x)
        return np.concatenate([np.log(predict(theta, r, rho, n, X)) - np.log(c) for r, n, w, c, rho, X in parts])

    x = least_squares(resid, np.zeros(len(free))).x
    res = resid(x)
    y = np.concatenate([np.log(c) for r, n, w, c, rho, X in parts])
    return full(x), 1 - res.var() / y.var(), res.std()


def evaluate(data):
    runs = data["runs"]
    scenes = sorted(set(r["scene"] for r in runs))
    theta, r2, rms = fit(runs)
    rows, pairs = [], {"eq4": 0, "fit": 0, "total": 0}
    for s in scenes:
        t_out = fit([r for r in runs if r["scene"] != s])[0]
        mine = [r for r in runs if r["scene"] == s]
        for r in mine:
            n, w, c, rho, X = features(r)
            r["predicted"] = r["inner"] + float(np.sum(w * predict(t_out, r, rho, n, X)))
        for a, b in itertools.combinations(mine, 2):
            if a["points"] != b["points"] or a["final"] == b["final"]:
                continue
            truth = a["final"] < b["final"]
            pairs["total"] += 1
            pairs["eq4"] += (a["eq4"] < b["eq4"]) == truth
            pairs["fit"] += (a["predicted"] < b["predicted"]) == truth
        pred = [r["predicted"] / r["final"] for r in mine]
        eq4 = [r["eq4"] / r["final"] for r in mine]
        spread = [max(features(r)[2] / features(r)[0]) / min(features(r)[2] / features(r)[0]) for r in mine]
        rows.append({"scene": s, "predicted_over_final": [min(pred), max(pred)], "eq4_over_final": [min(eq4), max(eq4)],
                     "per_primitive_spread": [min(spread), max(spread)]})
    return {"theta": list(theta), "a": math.exp(theta[0]), "b": list(theta[1:]), "r2_ln_cost": r2, "rms_ln_cost": rms,
            "leaves": int(sum(len(r["leaves"]) for r in runs)), "pairs": pairs, "scenes": rows}


def report(res, out, task, oracle=None):
    rt = task["stem"].endswith("_rt")
    lines = ["# The expansion-aware leaf term" + (" of the SAH (rt)" if rt else ""), "",
             "`build/venv/bin/python3 scripts/leaf_term_fit.py%s` (this 2-core VM). " % (" --task rt" if rt else "") +
             ("The fit and its checks are leaf_term.md's (the VVH term). " if rt else "") +
             __doc__.split("\n\n")[task["doc"]].replace("\n", " "), "",
             "Fit on all %d non-empty top leaves: a = %.4g, b = [%s]; R^2 of ln C %.3f, rms %.3f (a factor %.2f)." %
             (res["leaves"], res["a"], ", ".join("%.4g" % x for x in res["b"]), res["r2_ln_cost"], res["rms_ln_cost"],
              math.exp(res["rms_ln_cost"])), "",
             "Pairs of tops ranked as their final costs rank them (scene left out of the fit): Eq. 4's ci N %d of %d, "
             "the fitted term %d of %d." % (res["pairs"]["eq4"], res["pairs"]["total"], res["pairs"]["fit"],
                                             res["pairs"]["total"]), ""]
    rows = [[s["scene"], "%.3f-%.3f" % tuple(s["predicted_over_final"]), "%.0f-%.0f" % tuple(s["eq4_over_final"]),
             "%.0f-%.0f" % tuple(s["per_primitive_spread"])] for s in res["scenes"]]
    lines += md_table(["scene (left out)", "predicted / final cost", "Eq. 4 top cost / final cost",
                       "spread of C / N over a top's leaves"], rows)
    lo = min(s["eq4_over_final"][0] for s in res["scenes"])
    hi = max(s["eq4_over_final"][1] for s in res["scenes"])
    p = res["pairs"]
    lines += ["", "Eq. 4 prices each top leaf at ci N, %.0f-%.0f times what the whole expanded tree costs, so the "
              "top's own objective is all leaf counts and no traversal; the fitted term puts the top's cost on the "
              "final tree's scale. Ranking two tops of one scene right needs the few-per-cent differences between "
              "them, below the fit's error per leaf: the fit ranks %d of %d pairs right (%.0f %%), Eq. 4 %d (%.0f %%; "
              "a coin: half)." % (lo, hi, p["fit"], p["total"], 100.0 * p["fit"] / max(p["total"], 1), p["eq4"],
                                  100.0 * p["eq4"] / max(p["total"], 1))]
    if oracle:
        more, summary = oracle_lines(oracle, task["scale"])
        lines += [l.replace("a factor %.2f rms", "a factor %.2f rms" % math.exp(res["rms_ln_cost"])) for l in more]
        res["oracle"] = summary
    with open(os.path.join(out, task["stem"] + ".md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(out, task["stem"] + ".json"), "w") as f:
        json.dump(res, f, indent=1)


def main():
    ap = study_parser(__doc__)
    ap.add_argument("--task", choices=sorted(TASKS), default="nn", help="nn: the VVH term; rt: the SAH term")
    ap.add_argument("--report", action="store_true", help="fit and report from the committed data only")
    ap.add_argument("--no-oracle", action="store_true", help="the fit only (before the term is in the code)")
    args = ap.parse_args()
    task = TASKS[args.task]
    path = os.path.join(ROOT, args.out, task["stem"] + "_data.json")
    if not args.report or not os.path.exists(path):
        with open(path, "w") as f:
            json.dump(collect(args), f)
    with open(path) as f:
        data = json.load(f)
    res = evaluate(data)
    opath = os.path.join(ROOT, args.out, task["stem"] + "_oracle.json")
    oracle = None
    if not args.no_oracle:
        if not args.report or not os.path.exists(opath):
            with open(opath, "w") as f:
                json.dump(collect_oracle(args), f, indent=1)
        with open(opath) as f:
            oracle = json.load(f)
    report(res, os.path.join(ROOT, args.out), task, oracle)
    print("LeafTerm::%s: a = %.17g, b = {%s}" % (task["fitted"], res["a"], ", ".join("%.17g" % x for x in res["b"])))
    print("pairs eq4 %d / fit %d of %d" % (res["pairs"]["eq4"], res["pairs"]["fit"],
                                          res["pairs"]["total"]))


if __name__ == "__main__":
    main()
