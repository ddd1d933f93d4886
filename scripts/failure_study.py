#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Where the builders fail (issue 19 item 5): every k-d builder on point sets made to break them,
through the command line a user runs (`nkd build --points-file P --task nn --json`).

Sets: uniform (the reference), heavy clustering (64 anisotropic Gaussians, power-law sizes),
a power-law radial density, extreme anisotropy (1e4 : 1 : 1e-3), a plane, a line, heavy
duplicates (500 distinct points x 400), tiny N (40 points), huge N (4M), and a shared scene's
samples rotated and scaled far beyond the training set (37 degrees about an oblique axis, x 1e4,
offset 1e5). SAH: a mesh of long thin triangles (1e4 : 1 slivers), written as .glb, `--task rt`.

Builders: full (greedy, fast split search, on every point), full_exact (exact sweeps), binned
(binned top), greedy (greedy top, fast expansion), oracle (depth 4), neural_recursive and
neural_greedy (the model's top forced at depth 5, no check), neural_checked (depth 5 with the
check), default (`--builder neural`: the policy decides). Per set: each builder's final cost over
the best of them, its build time, and the default against full (the issue's 2 % bound).

    build/venv/bin/python3 scripts/failure_study.py [--points 200000] [--json]
Writes docs/results/failure_study.json and .md; scripts/plot_results.py draws failure_study.png.
"""
import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NKD = os.path.join(ROOT, "build", "bin", "nkd")
BUILDERS = {
    "full": ["--builder", "full"],
    "full_exact": ["--builder", "full", "--expansion", "exact"],
    "binned": ["--builder", "binned"],
    "greedy": ["--builder", "greedy"],
    "oracle": ["--builder", "oracle", "--depth", "4"],
    "neural_recursive": ["--builder", "neural", "--depth", "5", "--check", "0"],
    "neural_greedy": ["--builder", "neural", "--depth", "5", "--check", "0", "--inference", "greedy"],
    "neural_checked": ["--builder", "neural", "--depth", "5"],
    "default": ["--builder", "neural"],
}


def point_sets(n, rng):
    sets = {"uniform": rng.random((n, 3))}
    k = 64
    w = 1.0 / np.arange(1, k + 1) ** 1.2
    w /= w.sum()
    c, s = rng.random((k, 3)), 0.002 + 0.05 * rng.random((k, 3))
    which = rng.choice(k, size=n, p=w)
    sets["clustered"] = c[which] + rng.standard_normal((n, 3)) * s[which]
    d = rng.standard_normal((n, 3))
    sets["power_law"] = d / np.linalg.norm(d, axis=1, keepdims=True) * (rng.random((n, 1)) ** 4)
    sets["anisotropic"] = rng.random((n, 3)) * [1e4, 1.0, 1e-3]
    p = rng.random((n, 3))
    p[:, 2] = 0.5
    sets["plane"] = p
    line = np.zeros((n, 3))
    line[:, 0] = rng.random(n)
    sets["line"] = line
    sets["duplicates"] = np.repeat(rng.random((500, 3)), (n + 499) // 500, axis=0)[:n]
    sets["tiny_40"] = rng.random((40, 3))
    sets["huge_4M"] = rng.random((4_000_000, 3))
    return sets


def rotated_scene(n):
    """A shared scene's surface samples (through nkd query's sampler) rotated, scaled and moved."""
    import nkd
    scene = os.path.join(ROOT, "data", "koala_scan.glb")
    p = nkd.load_scene(scene).sample(n, seed=1).astype(np.float64)
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    a = np.radians(37.0)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    return (p @ R.T) * 1e4 + 1e5


def write_glb(path, v, t):
    """A minimal glTF 2.0 binary: one mesh, one node, POSITION float32 and uint32 indices."""
    v = np.ascontiguousarray(v, np.float32)
    t = np.ascontiguousarray(t, np.uint32)
    bin_ = v.tobytes() + t.tobytes()
    gltf = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]}],
            "buffers": [{"byteLength": len(bin_)}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": v.nbytes},
                            {"buffer": 0, "byteOffset": v.nbytes, "byteLength": t.nbytes}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
                           "min": v.min(0).tolist(), "max": v.max(0).tolist()},
                          {"bufferView": 1, "componentType": 5125, "count": t.size, "type": "SCALAR"}]}
    js = json.dumps(gltf).encode()
    js += b" " * (-len(js) % 4)
    bin_ += b"\0" * (-len(bin_) % 4)
    with open(path, "wb") as f:
        f.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + 8 + len(bin_)))
        f.write(struct.pack("<II", len(js), 0x4E4F534A) + js)
        f.write(struct.pack("<II", len(bin_), 0x004E4942) + bin_)


def slivers(n, rng):
    """n long thin triangles (length 1, width 1e-4) in random directions in the unit cube."""
    c = rng.random((n, 3))
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e = np.cross(d, rng.standard_normal((n, 3)))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    v = np.stack([c - 0.5 * d, c + 0.5 * d, c + 1e-4 * e], 1).reshape(-1, 3)
    return v, np.arange(3 * n, dtype=np.uint32).reshape(n, 3)


def run(args):
    p = subprocess.run([NKD, "build"] + args + ["--json"], capture_output=True, text=True)
    if p.returncode != 0:
        return {"error": (p.stderr or p.stdout).strip().splitlines()[-1]}
    j = json.loads(p.stdout)
    return {"cost": j["final"]["cost"], "build_ms": j["ms"]["build"], "build_with_setup_ms": j["ms"]["build_with_setup"],
            "nodes": j["final"]["nodes"], "neural_used": j.get("neural", {}).get("used"),
            "pruned": j["check"]["pruned"], "replaced": j["check"]["replaced"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=200000)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rng = np.random.default_rng(19)
    sets = point_sets(a.points, rng)
    sets["rotated_scaled_scene"] = rotated_scene(a.points)
    out = {"machine": "2-core shared VM (Debian 12), PoCL 3.1 CPU device, 2 threads",
           "command": "build/venv/bin/python3 scripts/failure_study.py " + " ".join(sys.argv[1:]), "nn": [], "rt": []}
    with tempfile.TemporaryDirectory() as tmp:
        for name, pts in sets.items():
            f = os.path.join(tmp, f"{name}.npy")
            np.save(f, pts.astype(np.float32))
            print(f"{name}: {len(pts)} points", file=sys.stderr, flush=True)
            res = {b: run(["--task", "nn", "--points-file", f] + extra) for b, extra in BUILDERS.items()}
            out["nn"].append({"set": name, "points": len(pts), "builders": res})
        v, t = slivers(50000, rng)
        g = os.path.join(tmp, "slivers.glb")
        write_glb(g, v, t)
        print("slivers: SAH", file=sys.stderr, flush=True)
        # rt: leaves expanded by Embree (no expansion choice), no check, the SAH model's depth 4.
        rt_builders = {"full": ["--builder", "full"], "binned": ["--builder", "binned"], "greedy": ["--builder", "greedy"],
                       "oracle": ["--builder", "oracle", "--depth", "4"],
                       "neural_recursive": ["--builder", "neural", "--depth", "4"],
                       "neural_greedy": ["--builder", "neural", "--depth", "4", "--inference", "greedy"],
                       "default": ["--builder", "neural"]}
        rt = {b: run([g, "--task", "rt"] + extra) for b, extra in rt_builders.items()}
        out["rt"].append({"set": "slivers_50K", "triangles": len(t), "builders": rt})
    for group in out["nn"] + out["rt"]:
        costs = [r["cost"] for r in group["builders"].values() if "cost" in r]
        best = min(costs) if costs else float("nan")
        for r in group["builders"].values():
            if "cost" in r:
                r["cost_vs_best"] = r["cost"] / best if best > 0 else 1.0
        d, f = group["builders"].get("default", {}), group["builders"].get("full", {})
        if "cost" in d and "cost" in f:
            group["default_vs_full"] = d["cost"] / f["cost"] if f["cost"] > 0 else 1.0
    path = os.path.join(ROOT, "docs", "results", "failure_study.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)
    write_md(out, os.path.join(ROOT, "docs", "results", "failure_study.md"))
    if a.json:
        print(json.dumps(out, indent=1))


def write_md(out, path):
    names = list(BUILDERS)
    L = ["# Where the builders fail", "", f"{out['machine']}. Command: `{out['command']}`. Each cell: final cost over "
         "the best builder's on that set (1.000 = the best), and the build time in ms (`ms.build`: top, check, "
         "populate, expand; without the OpenCL set-up). An error cell is nkd's message (a refusal, not a crash). "
         "Costs are nkd's normalised VVH (nn) and SAH (rt).", "",
         "| set | points | " + " | ".join(names) + " | default / full |", "|---|---:|" + "---:|" * (len(names) + 1)]
    for g in out["nn"] + out["rt"]:
        cells = []
        for b in names:
            r = g["builders"].get(b)
            if r is None:
                cells.append("-")
            elif "error" in r:
                cells.append("error: " + r["error"][:60].replace("|", "/"))
            else:
                cells.append(f"{r['cost_vs_best']:.3f}, {r['build_ms']:.0f}")
        n = g.get("points", g.get("triangles"))
        L.append(f"| {g['set']} | {n:,} | " + " | ".join(cells) + f" | {g.get('default_vs_full', float('nan')):.4f} |")
    worst = {}
    for g in out["nn"] + out["rt"]:
        for b, r in g["builders"].items():
            if "cost_vs_best" in r and r["cost_vs_best"] > worst.get(b, (0, ""))[0]:
                worst[b] = (r["cost_vs_best"], g["set"])
    L += ["", "## Each builder's worst set", "", "| builder | worst cost / best | on |", "|---|---:|---|"]
    for b in names:
        if b in worst:
            L.append(f"| {b} | {worst[b][0]:.3f} | {worst[b][1]} |")
    dv = [g["default_vs_full"] for g in out["nn"] + out["rt"] if "default_vs_full" in g]
    L += ["", f"The default against the greedy builder on all primitives: worst {max(dv):.4f}x "
          f"({'within' if max(dv) <= 1.02 else 'beyond'} the 2 % bound), best {min(dv):.4f}x."]
    with open(path, "w") as fh:
        fh.write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
