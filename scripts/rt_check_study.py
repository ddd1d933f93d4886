#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""The check of an rt top (issue 20 item 4, "whether to use a model at all, from measured gains"):
`nkd build SCENE --task rt --builder neural --model models/rt_sah_d4.nkdm --depth 4 --check N`
prunes the model's top on N of the triangles (check.h check_top_triangles: a split is kept only
where it costs less, expanded by the exact SAH builder over those triangles, than the greedy
builder's subtree from its node; the subset's trees priced as they stand). Per shared scene: the
final SAH cost over the greedy builder on all triangles (`--builder full`), the model alone
(`--check 0`) and checked on 1024, 2048 and 8192 triangles, with the check's time and the build's.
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
CHECKS = [0, 1024, 2048, 8192]
RUN = "rt_check.json"


def measure(args):
    rows = []
    for f in scene_files(args.scenes):
        path = os.path.join(args.scenes, f)
        full = nkd_build(args.nkd, [path, "--task", "rt", "--builder", "full"])
        row = {"scene": f, "triangles": full["primitives"], "full": {"cost": full["final"]["cost"],
                                                                      "ms_build": full["ms"]["build"]}}
        for n in CHECKS:
            j = nkd_build(args.nkd, [path, "--task", "rt", "--builder", "neural", "--model", MODEL, "--depth", 4,
                                     "--check", n])
            row[str(n)] = {"cost": j["final"]["cost"], "ms_build": j["ms"]["build"], "ms_check": j["ms"]["check"],
                           "pruned": j["check"]["pruned"], "replaced": j["check"]["replaced"],
                           "command": j["command"]}
        print(f, {k: round(v["cost"] / row["full"]["cost"], 4) for k, v in row.items() if isinstance(v, dict)},
              flush=True)
        rows.append(row)
    json.dump({"model": MODEL, "checks": CHECKS, "scenes": rows}, open(os.path.join(args.out, RUN), "w"), indent=1)


def report(args):
    run = json.load(open(os.path.join(args.out, RUN)))
    rows, ratio = [], {str(n): [] for n in CHECKS}
    for r in run["scenes"]:
        cells = [r["scene"].replace(".glb", ""), str(r["triangles"])]
        for n in CHECKS:
            v = r[str(n)]
            q = v["cost"] / r["full"]["cost"]
            ratio[str(n)].append(q)
            mark = " (root)" if v["replaced"] else f" ({v['pruned']} pruned)" if v["pruned"] else ""
            cells.append(f"{q:.4f}{mark if n else ''}")
        cells += [f"{r[str(n)]['ms_check']:.0f}" for n in CHECKS[1:]]
        cells.append(f"{r['0']['ms_build'] / r['full']['ms_build']:.2f} / " +
                     " / ".join(f"{r[str(n)]['ms_build'] / r['full']['ms_build']:.2f}" for n in CHECKS[1:]))
        rows.append(cells)
    name = lambda n: "model alone" if n == 0 else f"checked on {n}"
    lines = ["# The check of an rt top", "", "`build/venv/bin/python3 scripts/rt_check_study.py` (this 2-core VM, "
             f"2 threads; model `{run['model']}`, recursive inference, depth 4). " +
             __doc__.split("\n\n")[0].replace("\n", " "), "",
             "Final SAH cost over the full greedy build's (in brackets: where the check pruned the root, or how many "
             "inner nodes it made leaves); the check's ms; the build's time over the full build's.", ""]
    lines += md_table(["scene", "triangles"] + [name(n) for n in CHECKS] + [f"check ms ({n})" for n in CHECKS[1:]] +
                      ["build / full (alone / checked)"], rows)
    summary = {}
    for n in CHECKS:
        x = ratio[str(n)]
        summary[str(n)] = {"mean": statistics.mean(x), "worst": max(x), "above_1.02": sum(v > 1.02 for v in x),
                           "below_1": sum(v < 1 for v in x)}
    lines += ["", "Over the %d scenes: " % len(run["scenes"]) + "; ".join(
        "%s mean %.4f, worst %.4f, above 1.02 on %d, below 1 on %d" % (name(n), summary[str(n)]["mean"],
                                                                       summary[str(n)]["worst"],
                                                                       summary[str(n)]["above_1.02"],
                                                                       summary[str(n)]["below_1"])
        for n in CHECKS) + ".", ""]
    json.dump({**run, "summary": summary}, open(os.path.join(args.out, RUN), "w"), indent=1)
    open(os.path.join(args.out, "rt_check.md"), "w").write("\n".join(lines))
    print("\n".join(lines))


def main():
    study_main(__doc__, measure, report, lambda ap: ap.add_argument("--nkd", default="build/bin/nkd"))


if __name__ == "__main__":
    main()
