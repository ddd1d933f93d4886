#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""A/B of two nkd binaries on the same builds: each scene built by the old and the new binary in
turn, for --rounds rounds, with the same flags (`nkd build SCENE ARGS --json`). Reports each
binary's median `ms.build` and their ratio, and checks that both gave the same tree (final cost,
nodes and references equal), so a speed change that alters a tree is caught.

  build/venv/bin/python3 scripts/ab_build.py --old /tmp/nkd_old --new build/bin/nkd \\
      --args "--task rt --builder full" --rounds 3 --out docs/results/ab_rt_sweep.json
"""
import json
import os
import shlex
import statistics
import sys

from common import md_table, nkd_build, scene_files, study_parser


def main():
    ap = study_parser(__doc__, nkd=False)
    ap.add_argument("--old", required=True, help="the binary before the change")
    ap.add_argument("--new", default="build/bin/nkd", help="the binary after it")
    ap.add_argument("--args", default="--task rt --builder full", help="nkd build's flags, as one string")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--only", default="", help="comma-separated scene files (default: every shared scene)")
    ap.add_argument("--name", default="ab_build", help="the results' name under --out (.json and .md)")
    a = ap.parse_args()
    files = a.only.split(",") if a.only else scene_files(a.scenes)
    rows, same = [], True
    for f in files:
        ms = {"old": [], "new": []}
        tree = {}
        for _ in range(a.rounds):
            for which in ("old", "new"):
                j = nkd_build(getattr(a, which), [os.path.join(a.scenes, f)] + shlex.split(a.args))
                ms[which].append(j["ms"]["build"])
                tree[which] = (j["final"]["cost"], j["final"]["nodes"], j["references"])
        equal = tree["old"] == tree["new"]
        same &= equal
        old, new = statistics.median(ms["old"]), statistics.median(ms["new"])
        rows.append({"scene": f, "ms_old": ms["old"], "ms_new": ms["new"], "median_old": old, "median_new": new,
                     "ratio": new / old, "same_tree": equal, "final_cost": tree["new"][0], "nodes": tree["new"][1]})
        print(f"{f}: {old:.0f} -> {new:.0f} ms ({new / old:.2f}x), same tree: {equal}", file=sys.stderr, flush=True)
    ratios = sorted(r["ratio"] for r in rows)
    d = {"old": a.old, "new": a.new, "args": a.args, "rounds": a.rounds, "rows": rows,
         "median_ratio": statistics.median(ratios), "same_trees": same}
    json.dump(d, open(os.path.join(a.out, a.name + ".json"), "w"), indent=1)
    lines = [f"# A/B: `nkd build SCENE {a.args}`", "",
             f"`build/venv/bin/python3 scripts/ab_build.py --old {a.old} --new {a.new} --args \"{a.args}\" "
             f"--rounds {a.rounds}" + (f" --only {a.only}" if a.only else "") + f" --name {a.name}` (this 2-core VM; the two binaries alternate per round). Median `ms.build` of "
             "each, their ratio, and whether both built the same tree (final cost, nodes, references).", ""]
    lines += md_table(["scene", "old ms", "new ms", "new / old", "same tree"],
                      [[r["scene"], f"{r['median_old']:.0f}", f"{r['median_new']:.0f}", f"{r['ratio']:.2f}",
                        "yes" if r["same_tree"] else "NO"] for r in rows])
    lines += ["", f"Median ratio {d['median_ratio']:.2f} (range {ratios[0]:.2f}-{ratios[-1]:.2f}); "
              f"{'every tree the same' if same else 'SOME TREES DIFFER'}.", ""]
    open(os.path.join(a.out, a.name + ".md"), "w").write("\n".join(lines))
    print("\n".join(lines))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
