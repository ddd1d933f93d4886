#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""nkd from Python against what Python users have: scipy's cKDTree and pykdtree for points,
embreex for rays. Every tool is built and queried back to back in this one process, on the same
arrays, rounds rotated; medians.

Points: each shared scene's area-weighted surface samples (nkd.Mesh.sample) at --sizes, queries
its own 100K surface samples (another seed). Timed: build; 1-NN and 8-NN of the queries; for nkd
the binding's overhead (the Python call's wall time against the C++ call's own time,
nkd._nkd.last_call_ms). nkd.KDTree's builds: the default (neural, the policy decides) and 'full'.
cKDTree: workers=1 and -1. pykdtree: leafsize 16 (OpenMP threads for queries).
Rays: per scene, nkd.RayScene (neural, full, embree) and embreex's scene, built, then the same
random rays (origins on a sphere around the scene, aimed into its box) cast; hit agreement with
embreex is reported.

    build/venv/bin/python3 bench/bench_python.py [--rounds 3] [--scene FILE]... [--sizes 100000,1000000]
        [--big-scenes N] [--rays 200000] [--json]
Writes docs/results/python_bench.json and .md; scripts/plot_results.py draws python_bench.png.
"""
import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

import nkd
from nkd import _nkd

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
from common import scene_files  # noqa: E402


def timed(f):
    t = time.perf_counter()
    out = f()
    return out, (time.perf_counter() - t) * 1e3


def med(v):
    return statistics.median(v) if v else float("nan")


def point_tools(workers_all):
    import pykdtree.kdtree as pk
    from scipy.spatial import cKDTree
    return {
        "nkd_neural": (lambda p: nkd.KDTree(p), lambda t, q, k: t.query(q, k=k)),
        "nkd_full": (lambda p: nkd.KDTree(p, builder="full"), lambda t, q, k: t.query(q, k=k)),
        "pykdtree": (lambda p: pk.KDTree(p, leafsize=16), lambda t, q, k: t.query(q, k=k)),
        "ckdtree_w1": (lambda p: cKDTree(p), lambda t, q, k: t.query(q, k=k, workers=1)),
        "ckdtree_wall": (lambda p: cKDTree(p), lambda t, q, k: t.query(q, k=k, workers=workers_all)),
    }


def bench_points(points, queries, rounds):
    tools = point_tools(-1)
    rec = {n: {"build_ms": [], "knn1_ms": [], "knn8_ms": [], "cpp_build_ms": [], "cpp_knn1_ms": []} for n in tools}
    answers = {}
    for r in range(rounds):
        names = list(tools)
        names = names[r % len(names):] + names[:r % len(names)]
        for n in names:
            build, query = tools[n]
            t, ms = timed(lambda: build(points))
            rec[n]["build_ms"].append(ms)
            if n.startswith("nkd"):
                rec[n]["cpp_build_ms"].append(_nkd.last_call_ms())
                if r == 0:
                    rec[n]["neural_used"] = bool(t.report.get("neural", {}).get("used", False))
            (d1, i1), ms = timed(lambda: query(t, queries, 1))
            rec[n]["knn1_ms"].append(ms)
            if n.startswith("nkd"):
                rec[n]["cpp_knn1_ms"].append(_nkd.last_call_ms())
            _, ms = timed(lambda: query(t, queries, 8))
            rec[n]["knn8_ms"].append(ms)
            answers[n] = np.asarray(i1)
            del t
    out = {}
    for n, v in rec.items():
        o = {k: med(x) for k, x in v.items() if isinstance(x, list) and x}
        o["build_plus_knn1_ms"] = o["build_ms"] + o["knn1_ms"]
        if "neural_used" in v:
            o["neural_used"] = v["neural_used"]
        if n.startswith("nkd"):
            o["overhead_build"] = o["build_ms"] / o["cpp_build_ms"] - 1
            o["overhead_knn1"] = o["knn1_ms"] / o["cpp_knn1_ms"] - 1
        out[n] = o
    # Answers: nkd's 1-NN indices against cKDTree's (float64: may differ only at float32 ties).
    ref = answers["ckdtree_w1"]
    for n in ("nkd_neural", "nkd_full", "pykdtree"):
        out[n]["knn1_index_differs"] = int((answers[n] != ref).sum())
    return out


def random_rays(v, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = v.min(0), v.max(0)
    c, r = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    u = rng.normal(size=(n, 3))
    org = c + r * u / np.linalg.norm(u, axis=1, keepdims=True)
    target = lo + rng.random((n, 3)) * (hi - lo)
    return np.hstack([org, target - org]).astype(np.float32)


def bench_rays(mesh, rays, rounds):
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh
    v, t = mesh.vertices, mesh.triangles
    tris = v[t]
    org, dirs = rays[:, :3].copy(), rays[:, 3:].copy()

    def embreex_build():
        s = rtcs.EmbreeScene()
        TriangleMesh(s, tris)
        s.run(org[:1], dirs[:1])  # embreex commits the scene on the first query
        return s

    tools = {
        "nkd_neural": (lambda: nkd.RayScene(v, t), lambda s: s.cast_rays(rays)["primitive_ids"]),
        "nkd_full": (lambda: nkd.RayScene(v, t, builder="full"), lambda s: s.cast_rays(rays)["primitive_ids"]),
        "nkd_embree": (lambda: nkd.RayScene(v, t, builder="embree"), lambda s: s.cast_rays(rays)["primitive_ids"]),
        "embreex": (embreex_build, lambda s: s.run(org, dirs)),
    }
    rec = {n: {"build_ms": [], "trace_ms": [], "cpp_trace_ms": []} for n in tools}
    ids = {}
    for r in range(rounds):
        names = list(tools)
        names = names[r % len(names):] + names[:r % len(names)]
        for n in names:
            s, ms = timed(tools[n][0])
            rec[n]["build_ms"].append(ms)
            res, ms = timed(lambda: tools[n][1](s))
            rec[n]["trace_ms"].append(ms)
            if n.startswith("nkd"):
                rec[n]["cpp_trace_ms"].append(_nkd.last_call_ms())
            ids[n] = np.asarray(res).astype(np.int64)
            if n.startswith("nkd"):
                ids[n][ids[n] == nkd.INVALID_ID] = -1
            del s
    out = {n: {k: med(x) for k, x in v.items() if x} for n, v in rec.items()}
    for n in out:
        if "cpp_trace_ms" in out[n]:
            out[n]["overhead_trace"] = out[n]["trace_ms"] / out[n]["cpp_trace_ms"] - 1
        out[n]["rays_per_s"] = len(rays) / (out[n]["trace_ms"] / 1e3)
        out[n]["hit_miss_vs_embreex"] = int(((ids[n] >= 0) != (ids["embreex"] >= 0)).sum())
        out[n]["other_triangle_vs_embreex"] = int(((ids[n] != ids["embreex"]) & (ids[n] >= 0) & (ids["embreex"] >= 0)).sum())
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scene", action="append", help="only these shared scenes (file names)")
    ap.add_argument("--sizes", default="100000,1000000")
    ap.add_argument("--big-scenes", type=int, default=2, help="also 10M points on the first N scenes")
    ap.add_argument("--queries", type=int, default=100000)
    ap.add_argument("--rays", type=int, default=200000)
    ap.add_argument("--no-rays", action="store_true", help="points only")
    ap.add_argument("--suffix", default="", help="writes python_bench{suffix}.json and .md")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    scenes_dir = os.environ.get("NKD_SCENES", os.path.join(ROOT, "..", "shared", "scenes"))
    names = scene_files(scenes_dir, a.scene)
    sizes = [int(s) for s in a.sizes.split(",")]
    results = {"points": [], "rays": []}
    for si, name in enumerate(names):
        mesh = nkd.load_scene(os.path.join(scenes_dir, name))
        queries = mesh.sample(a.queries, seed=1001)
        for n in sizes + ([10_000_000] if si < a.big_scenes else []):
            print(f"{name}: {n} points", file=sys.stderr, flush=True)
            pts = mesh.sample(n, seed=1)
            results["points"].append({"scene": name.replace(".glb", ""), "points": n, "queries": a.queries,
                                      "tools": bench_points(pts, queries, a.rounds)})
        if a.no_rays:
            continue
        print(f"{name}: rays", file=sys.stderr, flush=True)
        results["rays"].append({"scene": name.replace(".glb", ""), "triangles": len(mesh.triangles), "rays": a.rays,
                                "tools": bench_rays(mesh, random_rays(mesh.vertices, a.rays, 5), a.rounds)})
    out = {"machine": f"2-core shared VM (Debian 12), PoCL 3.1 CPU device, {os.cpu_count()} threads, Python "
                      f"{sys.version.split()[0]}, nkd {nkd.__version__}",
           "command": "build/venv/bin/python3 bench/bench_python.py " + " ".join(sys.argv[1:]), **results}
    with open(os.path.join(ROOT, "docs", "results", f"python_bench{a.suffix}.json"), "w") as f:
        json.dump(out, f, indent=1)
    write_md(out, os.path.join(ROOT, "docs", "results", f"python_bench{a.suffix}.md"))
    if a.json:
        print(json.dumps(out, indent=1))


def write_md(out, path):
    pc = ["nkd_neural", "nkd_full", "pykdtree", "ckdtree_w1", "ckdtree_wall"]
    L = ["# nkd from Python against cKDTree, pykdtree and embreex", "",
         f"{out['machine']}. Command: `{out['command']}`. Medians; every tool built and queried back to back "
         "in one process on the same arrays (`bench/bench_python.py`). nkd_neural is `nkd.KDTree(points)` (the "
         "policy uses the model from 300K points), nkd_full `builder='full'`. Overhead: the Python call's wall "
         "time over the C++ call's own time.", "",
         "## Points: build, and build + 100K 1-NN (ms)", "",
         "| scene | points | " + " | ".join(pc) + " | neural used | build + 1-NN: neural / cKDTree(-1) | "
         "neural / pykdtree | overhead build | overhead 1-NN | 1-NN index differs (neural, full) |",
         "|---|---:|" + "---:|" * len(pc) + "---|---:|---:|---:|---:|---|"]
    for s in out["points"]:
        t = s["tools"]
        cells = [f"{t[c]['build_ms']:.0f} ({t[c]['build_plus_knn1_ms']:.0f})" for c in pc]
        n = t["nkd_neural"]
        L.append(f"| {s['scene']} | {s['points']:,} | " + " | ".join(cells) +
                 f" | {'yes' if n.get('neural_used') else 'no'} | "
                 f"{n['build_plus_knn1_ms'] / t['ckdtree_wall']['build_plus_knn1_ms']:.2f} | "
                 f"{n['build_plus_knn1_ms'] / t['pykdtree']['build_plus_knn1_ms']:.2f} | "
                 f"{100 * n['overhead_build']:.1f} % | {100 * n['overhead_knn1']:.1f} % | "
                 f"{n['knn1_index_differs']}, {t['nkd_full']['knn1_index_differs']} |")
    L += ["", "## Points: 100K queries, 1-NN and 8-NN (ms)", "",
          "| scene | points | " + " | ".join(f"{c} 1-NN / 8-NN" for c in pc) + " |", "|---|---:|" + "---:|" * len(pc)]
    for s in out["points"]:
        t = s["tools"]
        L.append(f"| {s['scene']} | {s['points']:,} | " +
                 " | ".join(f"{t[c]['knn1_ms']:.0f} / {t[c]['knn8_ms']:.0f}" for c in pc) + " |")
    rc = ["nkd_neural", "nkd_full", "nkd_embree", "embreex"]
    if not out["rays"]:
        rc = []
    L += [] if not rc else ["", "## Rays: build (ms), trace (Mrays/s), hit/miss and other-triangle differences from embreex", "",
          "cast_rays on nkd's tracers and on Embree's own scene (nkd_embree: rtcIntersect1 per ray, threaded), "
          "embreex's scene.run (its own loop). Overhead: cast_rays' wall time over the C++ trace.", "",
          "| scene | triangles | rays | " + " | ".join(rc) + " | overhead cast_rays (neural) |",
          "|---|---:|---:|" + "---:|" * len(rc) + "---:|"]
    for s in out["rays"]:
        t = s["tools"]
        L.append(f"| {s['scene']} | {s['triangles']:,} | {s['rays']:,} | " + " | ".join(
            f"{t[c]['build_ms']:.0f} ms, {t[c]['rays_per_s'] / 1e6:.2f} M/s, {t[c]['hit_miss_vs_embreex']}/"
            f"{t[c]['other_triangle_vs_embreex']}" for c in rc) + f" | {100 * t['nkd_neural']['overhead_trace']:.1f} % |")
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
