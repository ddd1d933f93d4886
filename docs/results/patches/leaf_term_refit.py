#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""The per-set leaf-term refit of docs/results/issues.md (issue 20, 2026-12-25): does the nn check
find better prunings when its expansion term is fitted on the point set itself? Needs a build with
leaf_term_refit.patch applied (NKD_LEAF_TERM="a,b0,b1,b2,b3,b4" replaces LeafTerm::fitted_vvh's
constants); a study, not a feature.

    git apply docs/results/patches/leaf_term_refit.patch && cmake --build build --target nkd
    build/venv/bin/python3 docs/results/patches/leaf_term_refit.py FIT.npy TEST.npy ...
    git apply -R docs/results/patches/leaf_term_refit.patch && cmake --build build --target nkd
FIT.npy: the set the term is fitted on (scripts/leaf_term_fit.py's least squares over the top
leaves of greedy tops at depths 5, 7, 9 and 11, expanded: 2K-31K points per leaf at 1M points).
Each TEST.npy: the default's final cost over the fast greedy build with the committed term, the
refit term, and the refit term on 32768 check points. The .npy sets are draw_study.py's draws.
"""
import json
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "scripts"))
import leaf_term_fit  # noqa: E402
from common import nkd_build  # noqa: E402

NKD = "build/bin/nkd"


def refit(path, depths=(5, 7, 9, 11)):
    runs = [leaf_term_fit.run_record(nkd_build(NKD, ["--points-file", path, "--task", "nn", "--builder", "greedy",
                                                     "--depth", d])) for d in depths]
    theta, r2, rms = leaf_term_fit.fit(runs)
    term = ",".join(["%.4f" % math.exp(theta[0])] + ["%.4f" % x for x in theta[1:]])
    print(f"fit on {os.path.basename(path)}: a,b = {term}; R^2 {r2:.3f}, rms of ln C {rms:.3f}", flush=True)
    return term


def main():
    term = refit(sys.argv[1])
    for f in sys.argv[2:]:
        full = nkd_build(NKD, ["--points-file", f, "--task", "nn", "--builder", "full"])["final"]["cost"]
        out = []
        variants = [("committed", None, []), ("refit", term, []), ("refit, 32K", term, ["--check", "32768"])]
        for label, env, extra in variants:
            e = dict(os.environ)
            if env:
                e["NKD_LEAF_TERM"] = env
            cmd = [NKD, "build", "--points-file", f, "--task", "nn", "--builder", "neural", "--json"] + extra
            r = json.loads(subprocess.run(cmd, capture_output=True, text=True, env=e, check=True).stdout)
            k = r["check"]
            out.append(f"{label} {r['final']['cost'] / full:.4f} (estimate {k['cost_kept'] / k['cost_greedy']:.3f})")
        print(os.path.basename(f), " | ".join(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
