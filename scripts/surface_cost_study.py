#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""The surface VVH against today's VVH tree (issue 20 item 2): nkd_bench_svh on every shared scene,
twice (two runs, each a file of its own), then the report and chart from those files alone.

Per scene: 1M area-weighted surface samples; 100K queries on the surface and 100K uniform in the
bounds; three trees: `vvh` (the greedy VVH tree at r = 1e-4, what --builder full builds today),
`vvh_r` (the same builder at the queries' radius r_q) and `svh` (the surface VVH at r_q,
build_svh.h); 1-NN and radius counts at r_q, one thread, in spatial and in input order; ratios to
vvh in the same run (median of per-round ratios). Every answer of the three trees is checked equal.
Then the same bench with --model: the neural hybrid expanded by the surface VVH, checked in the
surface cost and unchecked (two runs of their own).

  build/venv/bin/python3 scripts/surface_cost_study.py            # runs what is missing, then reports
  build/venv/bin/python3 scripts/surface_cost_study.py --report   # the report and chart only
"""
import json
import os
import statistics
import subprocess
import sys

from common import ROOT, md_table, study_main

RUNS = ["surface_cost_run1.json", "surface_cost_run2.json"]
# The neural hybrid on the surface VVH (nkd_bench_svh --model): its own two runs.
HYBRID_RUNS = ["surface_hybrid_run1.json", "surface_hybrid_run2.json"]
HYBRID_MODEL = "models/nn_vvh_d5.nkdm"


def measure(args):
    for names, extra in ((RUNS, []), (HYBRID_RUNS, ["--model", HYBRID_MODEL])):
        for name in names:
            path = os.path.join(args.out, name)
            if os.path.exists(path):
                continue
            cmd = ["build/bin/nkd_bench_svh", "--scenes", args.scenes, "--json", path] + extra
            print(" ".join(cmd), flush=True)
            subprocess.run(cmd, check=True, cwd=ROOT)


def hybrid_lines(args):
    """The neural hybrid expanded by the surface VVH, its top checked in the surface cost (hyb_svh)
    and unchecked, against the full trees of the same runs."""
    runs = [json.load(open(os.path.join(args.out, n))) for n in HYBRID_RUNS if os.path.exists(os.path.join(args.out, n))]
    if not runs:
        return [], {}
    rows, wins = [], {"hyb_svh": [0, 0], "svh": [0, 0]}
    for i, scene in enumerate(s["scene"] for s in runs[0]["scenes"]):
        per = [r["scenes"][i] for r in runs]
        cell = lambda tree, what: " / ".join(f"{p['surface']['spatial'][tree][what]:.3f}" for p in per)
        for tree in wins:
            for k, what in enumerate(("knn1_ratio", "radius_ratio")):
                wins[tree][k] += all(p["surface"]["spatial"][tree][what] <= 0.90 for p in per)
        h = per[0]["hybrids"]
        rows.append([scene, cell("svh", "knn1_ratio"), cell("hyb_svh", "knn1_ratio"), cell("hyb_svh_nocheck", "knn1_ratio"),
                     cell("svh", "radius_ratio"), cell("hyb_svh", "radius_ratio"),
                     cell("hyb_svh_nocheck", "radius_ratio"),
                     "greedy" if h["hyb_svh"]["check_replaced"] else str(h["hyb_svh"]["check_pruned"]),
                     f"{h['hyb_svh']['build_ms'] / per[0]['build_ms']['svh']:.2f}",
                     f"{h['hyb_svh_nocheck']['build_ms'] / per[0]['build_ms']['svh']:.2f}"])
    med = lambda tree, what: statistics.median(s["surface"]["spatial"][tree][what] for r in runs for s in r["scenes"])
    n = len(rows)
    summary = {"model": HYBRID_MODEL, "runs": len(runs),
               "scenes_hyb_svh_knn1_at_most_0.90_both_runs": wins["hyb_svh"][0],
               "scenes_hyb_svh_radius_at_most_0.90_both_runs": wins["hyb_svh"][1],
               "median_hyb_svh_knn1": med("hyb_svh", "knn1_ratio"), "median_hyb_svh_radius": med("hyb_svh", "radius_ratio"),
               "median_hyb_svh_nocheck_knn1": med("hyb_svh_nocheck", "knn1_ratio"),
               "median_svh_knn1": med("svh", "knn1_ratio"), "median_svh_radius": med("svh", "radius_ratio")}
    lines = ["", "## The neural hybrid on the surface VVH", "",
             f"`nkd_bench_svh --model {HYBRID_MODEL}` (two runs of their own, `{HYBRID_RUNS[0]}`, `{HYBRID_RUNS[1]}`; "
             "surface queries, spatial order, one thread; times over the greedy VVH tree's in the same run). "
             "`hyb_svh`: the model's top (depth 5, recursive inference) checked on 8192 of the points in the surface cost "
             "(the check scores each pruning by the surface VVH of its surface expansion, the points as the query "
             "sample), every top leaf expanded by the surface VVH; `hyb_svh_nocheck`: the same without the check; "
             "`svh`: the surface VVH over all points. Every answer equal to the VVH tree's.", ""]
    lines += md_table(["scene", "svh 1-NN", "hyb_svh 1-NN", "hyb_svh unchecked 1-NN", "svh radius", "hyb_svh radius",
                       "hyb_svh unchecked radius", "check: pruned nodes", "hyb_svh build / svh build",
                       "unchecked build / svh build"], rows)
    which = "in both runs" if len(runs) == 2 else "in the one run made (the second was not made for lack of time)"
    lines += ["", f"At most 0.90x {which}: hyb_svh 1-NN on {wins['hyb_svh'][0]} of {n} scenes, radius on "
                  f"{wins['hyb_svh'][1]} of {n}; svh in the same runs {wins['svh'][0]} and {wins['svh'][1]}. Medians: "
                  f"hyb_svh 1-NN {summary['median_hyb_svh_knn1']:.3f} (unchecked "
                  f"{summary['median_hyb_svh_nocheck_knn1']:.3f}, svh {summary['median_svh_knn1']:.3f}), radius "
                  f"{summary['median_hyb_svh_radius']:.3f} (svh {summary['median_svh_radius']:.3f}).", "",
              "Both runs were made on 2026-12-21 on this project's second VM (`pthread-haswell`); run 1's last "
              "five scenes (cessna_c172p to oa_sago2) with a training run on the same two cores, so their ratios "
              "are noisier (cessna's hyb_svh, whose check replaced the top by the surface VVH over all points, the "
              "svh tree, reads 1.070 against svh's 0.955 for what should be the same tree; run 2, on a quiet "
              "machine, 0.906 against 0.931). Reading: the check in the surface cost is what makes the hybrid "
              "pay on surface queries (the unchecked top is near the VVH tree's time); the model's top was "
              "trained on the VVH, not on this cost. The radius target (0.90x on 7 of 10 in two runs) is met; "
              "the 1-NN one is not: in both runs the hybrid is at most 0.90x on 4 scenes; in run 2, the quiet "
              "one, at most 0.92x on 9 of 10 (the surface VVH over all points: 4 of 10 in both runs too)."]
    return lines, summary


def table(runs):
    rows, wins = [], {"knn1": 0, "radius": 0}
    scenes = [s["scene"] for s in runs[0]["scenes"]]
    for i, scene in enumerate(scenes):
        per = [r["scenes"][i] for r in runs]
        cell = lambda qs, order, tree, what: " / ".join(f"{p[qs][order][tree][what]:.3f}" for p in per)
        both = lambda what: all(p["surface"]["spatial"]["svh"][what] <= 0.90 for p in per)
        wins["knn1"] += both("knn1_ratio")
        wins["radius"] += both("radius_ratio")
        rows.append([scene, f"{per[0]['radius_normalised']:.2e}", cell("surface", "spatial", "svh", "knn1_ratio"),
                     cell("surface", "input", "svh", "knn1_ratio"), cell("surface", "spatial", "svh", "radius_ratio"),
                     cell("surface", "input", "svh", "radius_ratio"), cell("uniform", "spatial", "svh", "knn1_ratio"),
                     cell("surface", "spatial", "vvh_r", "knn1_ratio"), cell("surface", "spatial", "vvh_r", "radius_ratio"),
                     f"{per[0]['build_ms']['svh'] / per[0]['build_ms']['vvh']:.1f}",
                     f"{per[0]['vvh_cost']['svh'] / per[0]['vvh_cost']['vvh']:.2f}"])
    return rows, wins, len(scenes)


def report(args):
    runs = [json.load(open(os.path.join(args.out, n))) for n in RUNS if os.path.exists(os.path.join(args.out, n))]
    if not runs:
        sys.exit("surface_cost_study: no runs to report")
    rows, wins, n = table(runs)
    med = lambda qs, order, tree, what: statistics.median(
        s[qs][order][tree][what] for r in runs for s in r["scenes"])
    summary = {"runs": len(runs), "scenes": n,
               "scenes_svh_knn1_at_most_0.90_both_runs": wins["knn1"],
               "scenes_svh_radius_at_most_0.90_both_runs": wins["radius"],
               "median_svh_knn1_surface_spatial": med("surface", "spatial", "svh", "knn1_ratio"),
               "median_svh_knn1_surface_input": med("surface", "input", "svh", "knn1_ratio"),
               "median_svh_radius_surface_spatial": med("surface", "spatial", "svh", "radius_ratio"),
               "median_svh_knn1_uniform_spatial": med("uniform", "spatial", "svh", "knn1_ratio"),
               "median_vvh_r_knn1_surface_spatial": med("surface", "spatial", "vvh_r", "knn1_ratio")}
    hlines, hsummary = hybrid_lines(args)
    json.dump({"summary": summary, "runs": RUNS[:len(runs)], "hybrid": hsummary},
              open(os.path.join(args.out, "surface_cost.json"), "w"), indent=1)
    lines = ["# Surface VVH against the VVH tree", "",
             "`build/venv/bin/python3 scripts/surface_cost_study.py` (`nkd_bench_svh`; this 2-core VM, one query "
             "thread; two runs, shown run 1 / run 2). Times relative to today's greedy VVH tree (r = 1e-4, leaves of 16) "
             "in the same run; r_q = the median nearest-neighbour distance of the points, the radius of the surface "
             "cost and of the radius queries (these runs estimated it from subsamples, within 5-15 % of the exact median "
             "on the 4 scenes checked; estimate_query_radius has since computed it exactly). Every answer of the three "
             "trees is equal.", ""]
    lines += md_table(["scene", "r_q (normalised)", "svh 1-NN surface, spatial", "svh 1-NN surface, input order",
                       "svh radius surface, spatial", "svh radius surface, input order", "svh 1-NN uniform",
                       "vvh at r_q 1-NN surface", "vvh at r_q radius surface", "svh build / vvh build",
                       "svh VVH cost / vvh"], rows)
    lines += ["", f"Surface 1-NN at most 0.90x in both runs on {wins['knn1']} of {n} scenes, radius on "
                  f"{wins['radius']} of {n} (target: 7 of 10). Medians over scenes and runs: 1-NN "
                  f"{summary['median_svh_knn1_surface_spatial']:.3f} (spatial order), "
                  f"{summary['median_svh_knn1_surface_input']:.3f} (input order), radius "
                  f"{summary['median_svh_radius_surface_spatial']:.3f}; uniform queries "
                  f"{summary['median_svh_knn1_uniform_spatial']:.3f}; the VVH builder at r_q alone "
                  f"{summary['median_vvh_r_knn1_surface_spatial']:.3f}.", "",
              "Reading: the gain on surface queries comes from the measure, not from the radius: the VVH builder at "
              "the same r_q gives about 0.98. The surface VVH is for queries drawn like the points: on uniform queries "
              "its trees are several times slower (they put no planes in empty space, where such queries start far "
              "from every point), so VVH stays the option for volume queries. Its trees cost 2-5x more in VVH, which "
              "is the issue's point: the VVH cost does not rank trees for surface queries. Its build (exact sorts per "
              "node, not tuned) takes 6-8x the fast VVH build's (that ratio is of the fast builder before the record "
              "layout of 2026-12-21, which made the VVH build faster and so the ratio larger). The model's training does "
              "not use it yet; the top check does (below)."]
    lines += hlines
    open(os.path.join(args.out, "surface_cost.md"), "w").write("\n".join(lines) + "\n")
    plot(runs, os.path.join(args.out, "surface_cost.png"))
    print("\n".join(lines))


def plot(runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    scenes = [s["scene"].replace(".glb", "") for s in runs[0]["scenes"]]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    panels = [
        (axes[0], "1-NN, surface queries", False,
         [("surface", "spatial", "svh", "knn1_ratio", "svh"), ("surface", "input", "svh", "knn1_ratio", "svh, input order"),
          ("surface", "spatial", "vvh_r", "knn1_ratio", "vvh at r_q")]),
        (axes[1], "radius count at r_q, surface queries", False,
         [("surface", "spatial", "svh", "radius_ratio", "svh"), ("surface", "input", "svh", "radius_ratio", "svh, input order"),
          ("surface", "spatial", "vvh_r", "radius_ratio", "vvh at r_q")]),
        (axes[2], "uniform queries (log)", True,
         [("uniform", "spatial", "svh", "knn1_ratio", "svh 1-NN"), ("uniform", "spatial", "svh", "radius_ratio", "svh radius"),
          ("uniform", "spatial", "vvh_r", "knn1_ratio", "vvh at r_q 1-NN")]),
    ]
    for ax, title, log, series in panels:
        for k, (qs, order, tree, what, label) in enumerate(series):
            for ri, r in enumerate(runs):
                y = [s[qs][order][tree][what] for s in r["scenes"]]
                x = [i + (k - 1) * 0.22 for i in range(len(scenes))]
                ax.scatter(x, y, s=20, marker="o" if ri == 0 else "x", color=f"C{k}", label=label if ri == 0 else None)
        ax.axhline(1.0, color="k", lw=0.8)
        if not log:
            ax.axhline(0.9, color="k", lw=0.6, ls="--")
            ax.set_ylim(0.6, 1.15)
        else:
            ax.set_yscale("log")
        ax.set_xticks(range(len(scenes)))
        ax.set_xticklabels(scenes, rotation=60, ha="right", fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("time / greedy VVH tree's")
    fig.suptitle("surface VVH against the greedy VVH tree (o run 1, x run 2; dashed: 0.90)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    study_main(__doc__, measure, report)
