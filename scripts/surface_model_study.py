#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""A top trained on the surface cost against the shipped one trained on VVH (issue 20 item 2, "in the
model's training"): both as the neural hybrid expanded by the surface VVH, checked in the surface cost
and unchecked, in one run of nkd_bench_svh per scene (`--model` the shipped nn_vvh_d5, `--model2`
nn_svh_d5, the same encoder fine-tuned from it with `surface_radius`: trainer/configs/nn_svh_d5.json).

Per scene: 1M area-weighted surface samples, 100K surface queries; every tree's cost in the surface
VVH over those queries at r_q (surface_node_costs: deterministic, the measure both tops are judged
by), and its 1-NN and radius-count times on one thread, spatial order, over the greedy VVH tree's in
the same run (median of per-round ratios). Every answer of every tree is checked equal in the bench.

  build/venv/bin/python3 scripts/surface_model_study.py            # runs what is missing, then reports
  build/venv/bin/python3 scripts/surface_model_study.py --run 2    # a second run (surface_model_run2.json)
  build/venv/bin/python3 scripts/surface_model_study.py --report   # the report only
The tables are run 1's; every run's counts, and the scenes at most 0.90x in every run, follow them.
"""
import json
import os
import statistics
import subprocess
import sys

from common import ROOT, md_table, study_main

RUN = "surface_model_run1.json"
run_file = lambda k: f"surface_model_run{k}.json"
MODELS = {"hyb": "models/nn_vvh_d5.nkdm", "hyb2": "models/nn_svh_d5.nkdm"}
TREES = [("svh", "surface VVH, all points"), ("hyb_svh", "VVH model, checked"),
         ("hyb2_svh", "surface model, checked"), ("hyb_svh_nocheck", "VVH model, unchecked"),
         ("hyb2_svh_nocheck", "surface model, unchecked")]


def measure(args):
    path = os.path.join(args.out, run_file(args.run))
    if os.path.exists(path):
        return
    cmd = ["build/bin/nkd_bench_svh", "--scenes", args.scenes, "--rounds", str(args.rounds), "--model", MODELS["hyb"],
           "--model2", MODELS["hyb2"], "--json", path]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)


def surface_cost(scene, tree):
    return scene["hybrids"][tree]["surface_cost"] if tree in scene["hybrids"] else scene["surface_cost"][tree]


def per_run_ratios(run):
    """Per scene of one run: the 1-NN and radius-count ratios over the VVH tree of every tree."""
    return {s["scene"]: {t: (s["surface"]["spatial"][t]["knn1_ratio"], s["surface"]["spatial"][t]["radius_ratio"])
                         for t, _ in TREES} for s in run["scenes"]}


def runs_lines(args):
    """Every run's counts at most 0.90x, and the scenes at most 0.90x in all of them (the issue's
    "in two runs")."""
    runs = []
    k = 1
    while os.path.exists(os.path.join(args.out, run_file(k))):
        runs.append(per_run_ratios(json.load(open(os.path.join(args.out, run_file(k))))))
        k += 1
    if len(runs) < 2:
        return [], {}
    rows, both = [], {}
    for t, name in TREES:
        cells = []
        for what in (0, 1):
            counts = [sum(r[s][t][what] <= 0.90 for s in r) for r in runs]
            every = sum(all(r[s][t][what] <= 0.90 for r in runs) for s in runs[0])
            meds = [statistics.median(r[s][t][what] for s in r) for r in runs]
            cells.append(" / ".join(map(str, counts)) + f" ({every} in every run)")
            cells.append(" / ".join(f"{x:.3f}" for x in meds))
            both[f"{t}_{'knn1' if what == 0 else 'radius'}"] = {"counts": counts, "every_run": every, "medians": meds}
        rows.append([name] + cells)
    lines = ["", f"## {len(runs)} runs", "", f"Scenes at most 0.90x the VVH tree's time in each run (of "
             f"{len(runs[0])}), and the medians, runs 1 / 2{' / ...' if len(runs) > 2 else ''} "
             f"(`{run_file(1)}`, `{run_file(2)}`):", ""]
    lines += md_table(["tree", "1-NN <= 0.90x", "1-NN median", "radius <= 0.90x", "radius median"], rows)
    return lines, both


def report(args):
    path = os.path.join(args.out, RUN)
    if not os.path.exists(path):
        sys.exit("surface_model_study: no run to report")
    run = json.load(open(path))
    rows, per_scene = [], []
    for s in run["scenes"]:
        sp = s["surface"]["spatial"]
        base = surface_cost(s, "svh")
        cost = {t: surface_cost(s, t) / base for t, _ in TREES}
        knn = {t: sp[t]["knn1_ratio"] for t, _ in TREES}
        rad = {t: sp[t]["radius_ratio"] for t, _ in TREES}
        build = {t: s["hybrids"][t]["build_ms"] / s["build_ms"]["svh"] for t, _ in TREES[1:]}
        per_scene.append({"scene": s["scene"], "surface_cost_over_svh": cost, "knn1_over_vvh": knn,
                          "radius_over_vvh": rad, "build_over_svh": build,
                          "check_pruned": {t: s["hybrids"][t]["check_pruned"] for t in ("hyb_svh", "hyb2_svh")}})
        rows.append([s["scene"].replace(".glb", "")] + [f"{cost[t]:.3f}" for t, _ in TREES[1:]] +
                    [f"{knn[t]:.3f}" for t, _ in TREES] + [f"{rad[t]:.3f}" for t, _ in TREES])
    med = {t: {what: statistics.median(p[what][t] for p in per_scene)
               for what in ("surface_cost_over_svh", "knn1_over_vvh", "radius_over_vvh", "build_over_svh")
               if t in per_scene[0][what]} for t, _ in TREES}
    lower = lambda a, b: sum(p["surface_cost_over_svh"][a] < p["surface_cost_over_svh"][b] for p in per_scene)
    at_most = lambda t, what: sum(p[what][t] <= 0.90 for p in per_scene)
    summary = {"run": RUN, "rounds": run["rounds"], "points": run["points"], "queries": run["queries"],
               "models": MODELS, "medians": med, "scenes": len(per_scene),
               "surface_model_cost_lower_unchecked": lower("hyb2_svh_nocheck", "hyb_svh_nocheck"),
               "surface_model_cost_lower_checked": lower("hyb2_svh", "hyb_svh"),
               "knn1_at_most_0.90": {t: at_most(t, "knn1_over_vvh") for t, _ in TREES},
               "radius_at_most_0.90": {t: at_most(t, "radius_over_vvh") for t, _ in TREES}}
    # The run's conditions: --note, else the note the last report kept (so --report regenerates it).
    out_json = os.path.join(args.out, "surface_model.json")
    note = args.note or (json.load(open(out_json)).get("note", "") if os.path.exists(out_json) else "")
    more, summary["runs"] = runs_lines(args)
    json.dump({"summary": summary, "scenes": per_scene, "note": note}, open(out_json, "w"), indent=1)
    names = [n for _, n in TREES]
    lines = ["# A top trained on the surface cost", "",
             "`build/venv/bin/python3 scripts/surface_model_study.py` (one run of `nkd_bench_svh --model "
             f"{MODELS['hyb']} --model2 {MODELS['hyb2']} --rounds {run['rounds']}`, `{RUN}`; this 2-core VM, one "
             "query thread). Both models are the compact encoder at depth 5 with recursive inference; the surface "
             "model is the shipped VVH model fine-tuned on the surface weights (`trainer/configs/nn_svh_d5.json`, "
             "docs/EQUATIONS.md). Every hybrid is expanded by the surface VVH; checked: its top pruned on 8192 points "
             "in the surface cost. Costs: each tree's surface VVH over the 100K surface queries at r_q, over the "
             "surface VVH over all points (svh); times: 1-NN and radius counts over the greedy VVH tree's in the "
             "same run. Every answer is equal to the VVH tree's.", ""]
    lines += md_table(["scene"] + [f"cost: {n}" for n in names[1:]] + [f"1-NN: {n}" for n in names] +
                      [f"radius: {n}" for n in names], rows)
    m = lambda t, what: f"{med[t][what]:.3f}"
    lines += ["", f"Medians over the {len(per_scene)} scenes. Surface cost over svh: VVH model "
                  f"{m('hyb_svh_nocheck', 'surface_cost_over_svh')} unchecked, {m('hyb_svh', 'surface_cost_over_svh')} "
                  f"checked; surface model {m('hyb2_svh_nocheck', 'surface_cost_over_svh')} unchecked, "
                  f"{m('hyb2_svh', 'surface_cost_over_svh')} checked. The surface model's tree costs less than the "
                  f"VVH model's on {summary['surface_model_cost_lower_unchecked']} of {len(per_scene)} scenes "
                  f"unchecked, {summary['surface_model_cost_lower_checked']} checked.",
              "", f"1-NN over the VVH tree: svh {m('svh', 'knn1_over_vvh')}, VVH model checked "
                  f"{m('hyb_svh', 'knn1_over_vvh')} (unchecked {m('hyb_svh_nocheck', 'knn1_over_vvh')}), surface model "
                  f"checked {m('hyb2_svh', 'knn1_over_vvh')} (unchecked {m('hyb2_svh_nocheck', 'knn1_over_vvh')}); at "
                  f"most 0.90x on {summary['knn1_at_most_0.90']['hyb_svh']} and "
                  f"{summary['knn1_at_most_0.90']['hyb2_svh']} of {len(per_scene)} scenes (checked, VVH and surface "
                  f"model). Radius counts: {m('hyb_svh', 'radius_over_vvh')} and {m('hyb2_svh', 'radius_over_vvh')} "
                  f"(at most 0.90x on {summary['radius_at_most_0.90']['hyb_svh']} and "
                  f"{summary['radius_at_most_0.90']['hyb2_svh']}).", "",
              f"Build time over svh's (the surface VVH over all points, median {statistics.median(s['build_ms']['svh'] for s in run['scenes']):.0f} ms; "
              "the surface expansion dominates every hybrid's): VVH model "
              f"{m('hyb_svh', 'build_over_svh')} checked, {m('hyb_svh_nocheck', 'build_over_svh')} unchecked; surface "
              f"model {m('hyb2_svh', 'build_over_svh')} checked, {m('hyb2_svh_nocheck', 'build_over_svh')} unchecked.",
              ""]
    if note:
        lines += [note, ""]
    lines += more + ([""] if more else [])
    open(os.path.join(args.out, "surface_model.md"), "w").write("\n".join(lines))
    print("\n".join(lines))


def main():
    def own(ap):
        ap.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds per query kind")
        ap.add_argument("--note", default="", help="a paragraph appended to the report (the run's conditions)")
        ap.add_argument("--run", type=int, default=1, help="which run to measure (surface_model_runN.json)")
    study_main(__doc__, measure, report, own)


if __name__ == "__main__":
    main()
