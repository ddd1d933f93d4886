#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""The check of an rt top (issue 20 item 4, "whether to use a model at all, from measured gains"):
`nkd build SCENE --task rt --builder neural --model models/rt_sah_d4.nkdm --depth 4 --check N`
prunes the model's top on N of the triangles (check.h check_top_triangles: a split is kept only
where it costs less, expanded by the exact SAH builder over those triangles, than the greedy
builder's subtree from its node). Two pricings of the subset's trees (`--check-pricing`): "sample",
as they stand, and "expansion", as the full mesh's would be (their leaves buckets of 16 triangles,
each at the fitted SAH expansion term for triangles/N times its count). Per shared scene: the final
SAH cost over the greedy builder on all triangles (`--builder full`), the model alone (`--check 0`)
and checked on 1024, 2048 and 8192 triangles in each pricing, with the check's time and the build's.
The explicit --depth 4 keeps the model on the small scenes that the default policy hands to the
greedy builder (below 50K triangles).

  build/venv/bin/python3 scripts/rt_check_study.py            # runs the builds, then reports
  build/venv/bin/python3 scripts/rt_check_study.py --report   # from docs/results/rt_check.json
"""
import json
import os
import statistics

from common import md_table, nkd_build, scene_files, study_main

MODEL = "models/rt_sah_d4.nkdm"
# (key, triangles checked, pricing): the model alone, then each size in each pricing.
CHECKS = [("0", 0, None)] + [(str(n), n, "sample") for n in (1024, 2048, 8192)] + \
         [(f"{n}x", n, "expansion") for n in (1024, 2048, 8192)]
RUN = "rt_check.json"


def name(key):
    n, pricing = next((n, p) for k, n, p in CHECKS if k == key)
    return "model alone" if n == 0 else f"{n}, {pricing}"


def measure(args):
    rows = []
    for f in scene_files(args.scenes):
        path = os.path.join(args.scenes, f)
        full = nkd_build(args.nkd, [path, "--task", "rt", "--builder", "full"])
        row = {"scene": f, "triangles": full["primitives"], "full": {"cost": full["final"]["cost"],
                                                                      "ms_build": full["ms"]["build"]}}
        for key, n, pricing in CHECKS:
            j = nkd_build(args.nkd, [path, "--task", "rt", "--builder", "neural", "--model", MODEL, "--depth", 4,
                                     "--check", n] + (["--check-pricing", pricing] if pricing else []))
            row[key] = {"cost": j["final"]["cost"], "ms_build": j["ms"]["build"], "ms_check": j["ms"]["check"],
                           "pruned": j["check"]["pruned"], "replaced": j["check"]["replaced"],
                           "estimate": j["check"]["cost_kept"], "pricing": j["check"]["pricing"],
                           "command": j["command"]}
        print(f, {k: round(v["cost"] / row["full"]["cost"], 4) for k, v in row.items() if isinstance(v, dict)},
              flush=True)
        rows.append(row)
    json.dump({"model": MODEL, "checks": [k for k, _, _ in CHECKS], "scenes": rows}, open(os.path.join(args.out, RUN), "w"), indent=1)


def report(args):
    run = json.load(open(os.path.join(args.out, RUN)))
    keys = run["checks"]
    rows, ratio = [], {k: [] for k in keys}
    for r in run["scenes"]:
        cells = [r["scene"].replace(".glb", ""), str(r["triangles"])]
        for k in keys:
            v = r[k]
            q = v["cost"] / r["full"]["cost"]
            ratio[k].append(q)
            mark = " (root)" if v["replaced"] else f" ({v['pruned']} pruned)" if v["pruned"] else ""
            cells.append(f"{q:.4f}{mark if k != '0' else ''}")
        rows.append(cells)
    lines = ["# The check of an rt top", "", "`build/venv/bin/python3 scripts/rt_check_study.py` (this 2-core VM, "
             f"2 threads; model `{run['model']}`, recursive inference, depth 4). " +
             __doc__.split("\n\n")[0].replace("\n", " "), "",
             "Final SAH cost over the full greedy build's (in brackets: where the check pruned the root, or how many "
             "inner nodes it made leaves); columns: triangles checked, pricing.", ""]
    lines += md_table(["scene", "triangles"] + [name(k) for k in keys], rows)
    times = [[r["scene"].replace(".glb", "")] + [f"{r[k]['ms_check']:.0f}" for k in keys[1:]] +
             [f"{r[k]['ms_build'] / r['full']['ms_build']:.2f}" for k in keys] for r in run["scenes"]]
    lines += ["", "The check's ms, and each build's time over the full build's (one run; the check is in the build's "
              "time):", ""]
    lines += md_table(["scene"] + [f"check ms ({name(k)})" for k in keys[1:]] +
                      [f"build / full ({name(k)})" for k in keys], times)
    summary = {}
    for k in keys:
        x = ratio[k]
        t = [r[k]["ms_build"] / r["full"]["ms_build"] for r in run["scenes"]]
        summary[k] = {"mean": statistics.mean(x), "worst": max(x), "above_1.02": sum(v > 1.02 for v in x),
                      "below_1": sum(v < 1 for v in x), "root_pruned": sum(r[k]["replaced"] for r in run["scenes"]),
                      "median_build_over_full": statistics.median(t)}
    lines += ["", "Over the %d scenes:" % len(run["scenes"]), ""]
    lines += md_table(["top", "mean", "worst", "above 1.02", "below 1", "root pruned", "build / full (median)"],
                      [[name(k), f"{v['mean']:.4f}", f"{v['worst']:.4f}", str(v["above_1.02"]), str(v["below_1"]),
                        str(v["root_pruned"]) if k != "0" else "", f"{v['median_build_over_full']:.2f}"]
                       for k, v in summary.items()])
    lines.append("")
    json.dump({**run, "summary": summary}, open(os.path.join(args.out, RUN), "w"), indent=1)
    open(os.path.join(args.out, "rt_check.md"), "w").write("\n".join(lines))
    print("\n".join(lines))


def main():
    study_main(__doc__, measure, report, lambda ap: ap.add_argument("--nkd", default="build/bin/nkd"))


if __name__ == "__main__":
    main()
