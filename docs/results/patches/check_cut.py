#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""The check-cut study of docs/results/issues.md (issue 20, 2026-12-25): where the nn check's
estimate goes wrong. Needs a build with check_cut.patch applied (the check on every point with
its greedy subtrees cut at NKD_CHECK_LEAF points, those priced by the fitted expansion term); the
patch is a study, not a feature, and is not in the library.

    git apply docs/results/patches/check_cut.patch && cmake --build build --target nkd
    build/venv/bin/python3 docs/results/patches/check_cut.py SCENE.glb | POINTS.npy ...
    git apply -R docs/results/patches/check_cut.patch && cmake --build build --target nkd
The .npy sets are draw_study.py's draws (draw_study.draw(name, 1000000, 1000 + d), saved with
np.save). Per set: the final cost over the fast greedy build and the check's ms, for the default
check (8192 points), the check on every point, and the cut at 256, 2048 and 16384 points.
"""
import json
import os
import subprocess
import sys

NKD = "build/bin/nkd"
RUNS = [("8K", [], None), ("all", ["--check", "all"], None), ("all/B256", ["--check", "all"], "256"),
        ("all/B2048", ["--check", "all"], "2048"), ("all/B16K", ["--check", "all"], "16384")]


def build(src, extra, env=None):
    e = dict(os.environ)
    if env:
        e["NKD_CHECK_LEAF"] = env
    cmd = [NKD, "build"] + src + ["--task", "nn", "--json"] + extra
    return json.loads(subprocess.run(cmd, capture_output=True, text=True, env=e, check=True).stdout)


def main():
    for f in sys.argv[1:]:
        src = ["--points-file", f] if f.endswith(".npy") else [f]
        full = build(src, ["--builder", "full"])["final"]["cost"]
        row = [os.path.basename(f)]
        for label, extra, env in RUNS:
            r = build(src, ["--builder", "neural"] + extra, env)
            row.append(f"{label} {r['final']['cost'] / full:.4f} ({r['ms']['check']:.0f} ms)")
        print(" | ".join(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
