#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""How far the surface VVH's weight of a top node is from its count share (issue 20, item 2: the
surface cost in training). For the cells of the greedy builder's tree over a scene's N surface
samples, down to depth D: the points within r_q of the cell (its box grown by r_q in L-infinity,
an upper bound of the surface VVH's ball test; r_q the median nearest-neighbour distance, as
build_svh.h estimates it) over the points inside it. 1 everywhere would make the surface weight
the count share.

    build/venv/bin/python3 scripts/surface_top_weights.py SCENE.glb [--depth 5] [--points 1000000]
Prints one line per scene (--json: the figures as JSON). Needs scipy (a test referee).
"""
import argparse
import json
import sys

import numpy as np
from scipy.spatial import cKDTree

import nkd


def cells(tree, depth):
    """The boxes of the tree's nodes at `depth` (or leaves above it)."""
    lo, hi = np.array(tree.bounds[:3]), np.array(tree.bounds[3:])
    out, stack = [], [(0, 0, lo, hi)]
    while stack:
        n, d, l, h = stack.pop()
        if d == depth or tree.axis[n] == 3:
            out.append((l, h))
            continue
        a, s = int(tree.axis[n]), float(tree.split[n])
        left_hi, right_lo = h.copy(), l.copy()
        left_hi[a] = right_lo[a] = s
        stack += [(n + 1, d + 1, l, left_hi), (int(tree.a[n]), d + 1, right_lo, h)]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--depth", type=int, default=5)
    ap.add_argument("--points", type=int, default=1000000)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for scene in a.scenes:
        pts = nkd.load_scene(scene).sample(a.points, seed=1)
        d, _ = cKDTree(pts).query(pts[::100], k=2)
        r = float(np.median(d[:, 1]))
        ratios = []
        for lo, hi in cells(nkd.KDTree(pts, builder="full").tree, a.depth):
            inside = int(np.all((pts >= lo) & (pts < hi), axis=1).sum())
            near = int(np.all((pts >= lo - r) & (pts <= hi + r), axis=1).sum())
            ratios.append(near / max(inside, 1))
        rows.append({"scene": scene, "radius": r, "cells": len(ratios), "median": float(np.median(ratios)),
                     "max": float(np.max(ratios))})
        if not a.json:
            v = rows[-1]
            print(f"{scene}: r_q {r:.3g}, {v['cells']} cells at depth {a.depth}: near / inside median "
                  f"{v['median']:.3f}, max {v['max']:.4g}")
    if a.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
