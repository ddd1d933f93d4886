#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""A/B of two nkd binaries on the same builds: each scene built by the old and the new binary in
turn, for --rounds rounds, with the same flags (`nkd build SCENE ARGS --json`). Reports each
binary's median `ms.build` and their ratio, and checks that both gave the same tree (final cost,
nodes and references equal), so a speed change that alters a tree is caught. With --render, the
same for BVHs: `nkd render SCENE ARGS` on a 128x128 image, its `bvh.ms_build` timed, and the SAH
cost, nodes, leaves, references and the image's bytes compared.

  build/venv/bin/python3 scripts/ab_build.py --old /tmp/nkd_old --new build/bin/nkd \\
      --args "--task rt --builder full" --rounds 3 --out docs/results --name ab_rt_sweep
"""
import hashlib
import json
import os
import shlex
import statistics
import subprocess
import sys

from common import md_table, nkd_build, scene_files, study_parser


def build_once(nkd, args):
    """`nkd build ARGS`: its build ms and the tree's identity (final cost, nodes, references)."""
    j = nkd_build(nkd, args)
    return j["ms"]["build"], (j["final"]["cost"], j["final"]["nodes"], j["references"])


def render_once(nkd, args):
    """`nkd render ARGS` on a small image: its BVH build ms and the BVH's identity (SAH cost, nodes,
    leaves, references, the image's bytes)."""
    out = f"/tmp/nkd_ab_render_{os.getpid()}.png"
    cmd = [nkd, "render"] + args + ["--width", "128", "--height", "128", "--paths", "1", "--bounces", "1",
                                   "--out", out, "--json"]
    b = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)["bvh"]
    image = hashlib.sha256(open(out, "rb").read()).hexdigest()
    os.remove(out)
    return b["ms_build"], (b.get("sah_cost"), b.get("nodes"), b.get("leaves"), b.get("references"), image)


def main():
    ap = study_parser(__doc__, nkd=False)
    ap.add_argument("--old", required=True, help="the binary before the change")
    ap.add_argument("--new", default="build/bin/nkd", help="the binary after it")
    ap.add_argument("--args", default="--task rt --builder full", help="nkd build's flags, as one string")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--only", default="", help="comma-separated scene files (default: every shared scene)")
    ap.add_argument("--name", default="ab_build", help="the results' name under --out (.json and .md)")
    ap.add_argument("--render", action="store_true", help="BVH builds through `nkd render` (see above)")
    a = ap.parse_args()
    files = a.only.split(",") if a.only else scene_files(a.scenes)
    rows, same = [], True
    for f in files:
        ms = {"old": [], "new": []}
        tree = {}
        for _ in range(a.rounds):
            for which in ("old", "new"):
                ms_build, tree[which] = (render_once if a.render else build_once)(
                    getattr(a, which), [os.path.join(a.scenes, f)] + shlex.split(a.args))
                ms[which].append(ms_build)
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
    verb = "render" if a.render else "build"
    lines = [f"# A/B: `nkd {verb} SCENE {a.args}`", "",
             f"`build/venv/bin/python3 scripts/ab_build.py --old {a.old} --new {a.new} --args \"{a.args}\" "
             f"--rounds {a.rounds}" + (" --render" if a.render else "") + (f" --only {a.only}" if a.only else "") + f" --name {a.name}` (this 2-core VM; the two binaries alternate per round). Median build ms of "
             "each, their ratio, and whether both built the same tree (" + ("SAH cost, nodes, leaves, references, image"
             if a.render else "final cost, nodes, references") + ").", ""]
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
