#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Build speed as users meet it: nkd against pykdtree, scipy's cKDTree, FLANN and nanoflann.

Per point set (every shared scene's 1M surface samples; uniform and clustered synthetic sets of
10K to 10M points), the same points.npy and queries.npy go to
  - build/bin/nkd_bench_peers: nkd's trees (neural default, greedy hybrid, full fast, full exact,
    binned), FLANN's exact single tree and nanoflann, timed back to back in one process, every nkd
    answer checked against FLANN's;
  - this process: pykdtree.kdtree.KDTree (leafsize 16) and scipy.spatial.cKDTree (workers=-1),
    timed back to back the same way;
  - the nkd command line as a user runs it (`nkd query --points-file P --queries Q --k 1`): the
    wall time of the process and the build time it reports (set-up and program build included).
Medians over --rounds. Writes docs/results/peers.json and peers.md; the charts come from
scripts/plot_results.py.

    build/venv/bin/python3 bench/bench_peers.py [--rounds 3] [--scene FILE]... [--no-synthetic]
        [--sizes 10000,100000,1000000,10000000] [--threads T] [--suffix S] [--json]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
from common import manifest  # noqa: E402


def median(v):
    return statistics.median(v) if v else float("nan")


def synthetic(kind, n, seed):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.random((n, 3), dtype=np.float32)
    # 64 anisotropic Gaussian clusters of power-law sizes in the unit cube
    k = 64
    w = 1.0 / np.arange(1, k + 1) ** 1.2
    w /= w.sum()
    centres = rng.random((k, 3))
    scales = 0.002 + 0.05 * rng.random((k, 3))
    which = rng.choice(k, size=n, p=w)
    return (centres[which] + rng.standard_normal((n, 3)) * scales[which]).astype(np.float32)


def python_tools(points, queries, sizes, rounds, threads):
    """pykdtree and cKDTree, built and queried back to back; ms medians."""
    import pykdtree.kdtree as pk
    from scipy.spatial import cKDTree

    out = {}
    tools = {
        "pykdtree": (lambda: pk.KDTree(points, leafsize=16), lambda t, q: t.query(q, k=1)),
        "scipy_ckdtree": (lambda: cKDTree(points), lambda t, q: t.query(q, k=1, workers=threads)),
    }
    built = {}
    for name in tools:
        out[name] = {"build_ms": [], "knn1_ms": {str(s): [] for s in sizes}}
    for r in range(rounds):
        names = list(tools)
        names = names[r % len(names):] + names[: r % len(names)]
        for name in names:
            t = time.perf_counter()
            built[name] = tools[name][0]()
            out[name]["build_ms"].append((time.perf_counter() - t) * 1e3)
        for s in sizes:
            q = queries[:s]
            for name in names:
                t = time.perf_counter()
                tools[name][1](built[name], q)
                out[name]["knn1_ms"][str(s)].append((time.perf_counter() - t) * 1e3)
    res = {}
    for name, v in out.items():
        b = median(v["build_ms"])
        res[name] = {"build_ms": b, "knn1_ms": {k: median(x) for k, x in v["knn1_ms"].items()}}
        res[name]["build_plus_knn1_ms"] = {k: b + x for k, x in res[name]["knn1_ms"].items()}
    # Answers: pykdtree's nearest distance equals cKDTree's (float64) up to float32 rounding.
    d_pk, _ = built["pykdtree"].query(queries[: min(sizes)], k=1)
    d_sp, _ = built["scipy_ckdtree"].query(queries[: min(sizes)], k=1)
    res["pykdtree"]["max_rel_diff_vs_scipy"] = float(np.max(np.abs(d_pk - d_sp) / np.maximum(d_sp, 1e-30)))
    return res


def nkd_process(nkd, pfile, qfile, rounds, threads):
    """The command a user runs; wall time of the whole process and the build it reports."""
    wall, build, query = [], [], []
    for _ in range(rounds):
        cmd = [nkd, "query", "--points-file", pfile, "--queries", qfile, "--k", "1", "--json"]
        if threads:
            cmd += ["--threads", str(threads)]
        t = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, check=True)
        wall.append((time.perf_counter() - t) * 1e3)
        j = json.loads(p.stdout)
        build.append(j["ms_build"])
        query.append(j["ms"])
    return {"process_wall_ms": median(wall), "build_ms": median(build), "knn1_ms": median(query),
            "queries": int(j["queries"]), "builder": j["build"]["builder"],
            "neural_used": bool(j["build"].get("neural", {}).get("used", False))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scene", action="append", help="only these shared scenes (file names)")
    ap.add_argument("--no-synthetic", action="store_true")
    ap.add_argument("--no-scenes", action="store_true")
    ap.add_argument("--sizes", default="10000,100000,1000000,10000000", help="synthetic point counts")
    ap.add_argument("--queries", default="100000,1000000")
    ap.add_argument("--threads", type=int, default=0, help="0: all (nkd default, pykdtree's OpenMP, workers=-1)")
    ap.add_argument("--suffix", default="")
    ap.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    a = ap.parse_args()
    bench = os.path.join(ROOT, "build", "bin", "nkd_bench_peers")
    nkd = os.path.join(ROOT, "build", "bin", "nkd")
    model = os.path.join(ROOT, "models", "nn_vvh_d5.nkdm")
    scenes_dir = os.environ.get("NKD_SCENES", os.path.join(ROOT, "..", "shared", "scenes"))
    qsizes = [int(x) for x in a.queries.split(",")]
    if a.threads:
        os.environ["OMP_NUM_THREADS"] = str(a.threads)
    py_threads = a.threads if a.threads else -1

    sets = []
    if not a.no_scenes:
        for r in manifest(scenes_dir):
            if a.scene and r["file"] not in a.scene:
                continue
            sets.append({"name": r["file"].replace(".glb", ""), "family": r["kind"], "scene": os.path.join(scenes_dir, r["file"])})
    if not a.no_synthetic:
        for kind in ("uniform", "clustered"):
            for n in [int(x) for x in a.sizes.split(",")]:
                sets.append({"name": f"{kind}_{n}", "family": f"synthetic {kind}", "kind": kind, "n": n})

    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in sets:
            pfile, qfile = os.path.join(tmp, "points.npy"), os.path.join(tmp, "queries.npy")
            cmd = [bench, "--model", model, "--rounds", str(a.rounds), "--queries", a.queries,
                   "--json", os.path.join(tmp, "cpp.json"), "--name", s["name"]]
            if a.threads:
                cmd += ["--threads", str(a.threads)]
            if "scene" in s:
                cmd += ["--scene", s["scene"], "--dump-dir", tmp]
            else:
                np.save(pfile, synthetic(s["kind"], s["n"], 1))
                np.save(qfile, synthetic(s["kind"], max(qsizes), 2))
                cmd += ["--points-file", pfile, "--queries-file", qfile]
                if s["n"] >= 5_000_000:  # the exact sweeps take seconds there
                    cmd += ["--tools", "neural,greedy,full,binned,flann,nanoflann"]
            print(f"{s['name']}: C++ tools", file=sys.stderr, flush=True)
            subprocess.run(cmd, check=True)
            with open(os.path.join(tmp, "cpp.json")) as f:
                cpp = json.load(f)
            points, queries = np.load(pfile), np.load(qfile)
            print(f"{s['name']}: pykdtree, cKDTree, nkd query process", file=sys.stderr, flush=True)
            py = python_tools(points, queries, qsizes, a.rounds, py_threads)
            proc = nkd_process(nkd, pfile, qfile, a.rounds, a.threads)
            tools = dict(cpp["tools"])
            tools.update(py)
            results.append({"name": s["name"], "family": s["family"], "points": int(len(points)),
                            "threads": cpp["threads"], "rounds": a.rounds, "tools": tools, "nkd_process": proc})

    out = {"machine": "2-core shared VM (Debian 12), PoCL 3.1 CPU device; " +
                      (f"{a.threads} thread(s)" if a.threads else "all threads (2)"),
           "command": "build/venv/bin/python3 bench/bench_peers.py " + " ".join(sys.argv[1:]),
           "sets": results}
    path = os.path.join(ROOT, "docs", "results", f"peers{a.suffix}.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    write_table(out, os.path.join(ROOT, "docs", "results", f"peers{a.suffix}.md"))
    if a.json:
        print(json.dumps(out, indent=1))


def write_table(out, path):
    q1 = "100000"
    cols = ["nkd_neural", "nkd_greedy", "nkd_full", "nkd_full_exact", "nkd_binned", "pykdtree", "scipy_ckdtree",
            "flann", "nanoflann"]
    lines = [f"# nkd against the tools users pick: build and 1-NN times", "",
             f"{out['machine']}. Command: `{out['command']}`. Medians of each set's rounds, tools timed back to "
             "back on the same points and queries (`bench/bench_peers.py`). nkd answers checked against FLANN's "
             "exact 1-NN (mismatches column). `nkd query` is the whole command a user runs: its reported build "
             "(OpenCL set-up and program build from the warm cache included) and the process's wall time "
             "(loading the .npy files and answering every query included).", "",
             "## Build (ms)", "",
             "| set | points | " + " | ".join(cols) + " | nkd query build | nkd query process |",
             "|---|---:|" + "---:|" * (len(cols) + 2)]
    for s in out["sets"]:
        t = s["tools"]
        cells = [f"{t[c]['build_ms']:.1f}" if c in t else "-" for c in cols]
        p = s["nkd_process"]
        lines.append(f"| {s['name']} | {s['points']} | " + " | ".join(cells) +
                     f" | {p['build_ms']:.1f} | {p['process_wall_ms']:.0f} |")
    for qk in sorted({k for s in out["sets"] for k in s["tools"]["flann"]["knn1_ms"]}, key=int):
        lines += ["", f"## {int(qk):,} 1-NN queries (ms), and build + queries", "",
                  "| set | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
        for s in out["sets"]:
            t = s["tools"]
            cells = [f"{t[c]['knn1_ms'][qk]:.1f} ({t[c]['build_plus_knn1_ms'][qk]:.0f})" if c in t else "-" for c in cols]
            lines.append(f"| {s['name']} | " + " | ".join(cells) + " |")
    lines += ["", "## Ratios (targets of issue 16)", "",
              "| set | neural build / pykdtree | full build / FLANN | neural (build + 100K) / pykdtree | "
              "1-NN throughput neural / pykdtree | neural build / full exact | neural build / full | "
              "VVH cost neural / full | nkd mismatches |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for s in out["sets"]:
        t = s["tools"]
        n, pk = t["nkd_neural"], t["pykdtree"]
        mm = sum(sum(t[c]["mismatches"].values()) for c in t if c.startswith("nkd_"))
        fe = f"{n['build_ms'] / t['nkd_full_exact']['build_ms']:.2f}" if "nkd_full_exact" in t else "-"
        lines.append(
            f"| {s['name']} | {n['build_ms'] / pk['build_ms']:.2f} | {t['nkd_full']['build_ms'] / t['flann']['build_ms']:.2f} | "
            f"{n['build_plus_knn1_ms'][q1] / pk['build_plus_knn1_ms'][q1]:.2f} | "
            f"{pk['knn1_ms'][q1] / n['knn1_ms'][q1]:.2f} | {fe} | {n['build_ms'] / t['nkd_full']['build_ms']:.2f} | "
            f"{n['cost'] / t['nkd_full']['cost']:.3f} | {mm} |")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
