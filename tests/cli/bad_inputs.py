#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Bad command lines and files against the nkd binary (issue 19): each case must end in a clear
error (exit 1 for bad input, 2 for bad usage, the message naming the file or flag and the
problem), never a crash (a signal), a hang (a timeout), a destroyed input or a partial output.

    python3 tests/cli/bad_inputs.py build/bin/nkd
Prints one line per case and 'N passed, N failed'; exits 1 on any failure."""
import hashlib
import os
import shutil
import struct
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def npy(path, descr, shape, payload):
    header = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (descr, shape)
    header += " " * ((64 - (10 + len(header) + 1) % 64) % 64) + "\n"
    with open(path, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + payload)


def points_npy(path, rows, scale=1.0, bad=None):
    vals = []
    for i in range(rows):
        vals += [((i * 37) % 101) * scale, ((i * 53) % 97) * scale, ((i * 71) % 89) * scale]
    if bad is not None:
        vals[4] = bad
    npy(path, "<f4", "(%d, 3)" % rows, struct.pack("<%df" % len(vals), *vals))


def digest(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest() if os.path.isfile(path) else None


def main():
    nkd = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "build", "bin", "nkd")
    tmp = tempfile.mkdtemp(prefix="nkd_bad_inputs_")
    scene = os.path.join(tmp, "koala.glb")
    shutil.copy(os.path.join(ROOT, "data", "koala_scan.glb"), scene)
    nn_model = os.path.join(ROOT, "models", "nn_vvh_d5.nkdm")
    rt_model = os.path.join(ROOT, "models", "rt_sah_d4.nkdm")
    pts = os.path.join(tmp, "pts.npy")
    points_npy(pts, 3000)
    rays = os.path.join(tmp, "rays.npy")
    npy(rays, "<f4", "(2, 6)", struct.pack("<12f", 0, 0, 10, 0, 0, -1, 0, 5, 0, 0, -1, 0))
    broken_model = os.path.join(tmp, "broken.nkdm")
    with open(nn_model, "rb") as f:
        open(broken_model, "wb").write(f.read()[:200])
    int_npy = os.path.join(tmp, "int.npy")
    npy(int_npy, "<i4", "(2, 3)", b"\0" * 24)
    shape_npy = os.path.join(tmp, "shape4.npy")
    npy(shape_npy, "<f4", "(2, 4)", b"\0" * 32)
    nan_npy = os.path.join(tmp, "nan.npy")
    points_npy(nan_npy, 10, bad=float("nan"))
    huge_npy = os.path.join(tmp, "huge.npy")
    points_npy(huge_npy, 100, scale=1e30)
    tiny_npy = os.path.join(tmp, "tiny.npy")
    points_npy(tiny_npy, 100, scale=1e-20)
    far_rays = os.path.join(tmp, "far_rays.npy")
    npy(far_rays, "<f4", "(1, 6)", struct.pack("<6f", 1e30, 0, 0, 0, 0, -1))
    other_pts = os.path.join(tmp, "other.npy")
    points_npy(other_pts, 3000, scale=1.5)
    tree = os.path.join(tmp, "t.nkdt")
    subprocess.run([nkd, "build", "--points-file", pts, "--task", "nn", "--builder", "greedy", "--out", tree],
                   check=True, capture_output=True)
    folder = os.path.join(tmp, "folder.glb")
    os.makedirs(folder)
    unwritable = "/proc/nkd-no-such-dir/out.nkdt"

    build = [nkd, "build", scene, "--task", "nn", "--points", "5000"]
    query = [nkd, "query", "--points-file", pts, "--num-queries", "100", "--k", "1"]
    cases = [
        # (name, argv, exit code, fragments that must appear in stderr, files that must be unchanged, files that must not exist)
        ("missing scene", [nkd, "info", os.path.join(tmp, "nope.glb")], 1, ["nope.glb", "cannot open"]),
        ("folder as scene", [nkd, "info", folder], 1, ["folder.glb", "not a regular file"]),
        ("unknown command", [nkd, "frobnicate"], 2, ["unknown command"]),
        ("unknown flag", build + ["--frobnicate"], 2, ["--frobnicate"]),
        ("missing task", [nkd, "build", scene], 2, ["--task"]),
        ("points not a number", build + ["--points", "abc"], 2, ["--points", "not an integer"]),
        ("points negative", build + ["--points", "-5"], 2, ["--points", "outside"]),
        ("depth huge", build + ["--depth", "99"], 2, ["--depth", "outside"]),
        ("samples zero", build + ["--samples", "0"], 2, ["--samples"]),
        ("radius nan", build + ["--radius", "nan"], 2, ["--radius"]),
        ("ct negative", build + ["--ct", "-1"], 2, ["--ct"]),
        ("bins too many", build + ["--bins", "100000"], 2, ["--bins"]),
        ("bucket zero", build + ["--bucket", "0"], 2, ["--bucket"]),
        ("check not a count", build + ["--builder", "neural", "--check", "most"], 2, ["--check", "'all'"]),
        ("check pricing unknown", build + ["--builder", "neural", "--check-pricing", "dense"], 2,
         ["--check-pricing", "dense", "sample or expansion"]),
        ("check pricing with full", build + ["--builder", "full", "--check-pricing", "expansion"], 2,
         ["--check-pricing", "--builder full"]),
        ("check with full", build + ["--builder", "full", "--check", "100"], 2, ["--check", "--builder full"]),
        ("check pricing with rt unchecked", [nkd, "build", scene, "--task", "rt", "--builder", "greedy", "--check-pricing", "sample"], 2,
         ["--check-pricing", "--check N"]),
        ("query check pricing unknown", [nkd, "query", "--points-file", pts, "--k", "1", "--check-pricing", "x"], 2,
         ["--check-pricing", "sample or expansion"]),
        ("build threads zero", build + ["--threads", "0"], 2, ["--threads", "outside"]),
        ("bad expansion", build + ["--expansion", "magic"], 2, ["--expansion", "magic"]),
        ("bad leaf term", build + ["--builder", "oracle", "--leaf-term", "cubic"], 2, ["leaf term", "cubic"]),
        ("leaf term without oracle", build + ["--leaf-term", "expansion"], 2, ["--leaf-term", "oracle"]),
        ("empty leaf term", build + ["--builder", "oracle", "--leaf-term", ""], 2,
         ["leaf term", "expected linear or expansion"]),
        ("k too large", query + ["--k", "1000"], 2, ["--k"]),
        ("damaged model", build + ["--builder", "neural", "--model", broken_model], 1, ["broken.nkdm"]),
        ("wrong-task model", build + ["--builder", "neural", "--model", rt_model], 1, ["rt_sah_d4.nkdm", "task"]),
        ("npy int dtype", [nkd, "query", "--points-file", int_npy, "--k", "1"], 1, ["int.npy", "dtype <i4"]),
        ("npy 4 columns", [nkd, "query", "--points-file", shape_npy, "--k", "1"], 1, ["shape4.npy", "is not (N, 3)"]),
        ("npy NaN", [nkd, "query", "--points-file", nan_npy, "--k", "1"], 1, ["nan.npy", "NaN/Inf"]),
        ("coordinates 1e30", [nkd, "query", "--points-file", huge_npy, "--k", "1"], 1, ["beyond +-1e18"]),
        ("extent 1e-20", [nkd, "query", "--points-file", tiny_npy, "--k", "1", "--builder", "full"], 1,
         ["below 1e-15"]),
        ("queries 1e30", query + ["--queries", huge_npy], 1, ["huge.npy", "beyond +-1e18"]),
        ("rays 1e30", [nkd, "trace", scene, "--rays", far_rays, "--out", os.path.join(tmp, "h.npy")], 1,
         ["far_rays.npy", "beyond +-1e18"]),
        ("unwritable --out", build + ["--out", unwritable], 1, [unwritable]),
        ("--out is the scene", build + ["--out", scene], 1, ["would overwrite the input"], [scene]),
        ("--dump-json is the scene", build + ["--dump-json", scene], 1, ["would overwrite the input"], [scene]),
        ("--out-indices is the points", query + ["--out-indices", pts], 1, ["would overwrite the input"], [pts]),
        ("--out-indices is the points but for .npy", query + ["--out-indices", pts[:-4]], 1,
         ["would overwrite the input"], [pts]),
        ("trace --out is the rays", [nkd, "trace", scene, "--rays", rays, "--out", rays], 1,
         ["would overwrite the input"], [rays]),
        ("render --out is the scene", [nkd, "render", scene, "--out", scene, "--width", "8", "--height", "8"], 1,
         ["would overwrite the input"], [scene]),
        ("render --leaves unknown", [nkd, "render", scene, "--leaves", "scenes", "--width", "8", "--height", "8"], 2,
         ["unknown leaves", "scenes"]),
        ("render --split-capacity negative", [nkd, "render", scene, "--split-capacity", "-0.5", "--width", "8",
                                              "--height", "8"], 2, ["--split-capacity", "-0.5"]),
        ("render --split-capacity nan", [nkd, "render", scene, "--split-capacity", "nan", "--width", "8",
                                         "--height", "8"], 2, ["--split-capacity", "nan"]),
        ("tree over other points", [nkd, "query", "--points-file", other_pts, "--tree", tree, "--k", "1"], 1,
         ["t.nkdt", "built over other points"]),
        ("tree is a scene", [nkd, "query", "--points-file", pts, "--tree", scene, "--k", "1"], 1,
         ["koala.glb", "bad magic"]),
    ]
    passed = failed = 0
    for case in cases:
        name, argv, want, frags = case[:4]
        keep = case[4] if len(case) > 4 else []
        before = {p: digest(p) for p in keep}
        try:
            r = subprocess.run(argv, capture_output=True, text=True, timeout=120)
            problems = []
            if r.returncode < 0:
                problems.append(f"killed by signal {-r.returncode}")
            elif r.returncode != want:
                problems.append(f"exit {r.returncode}, expected {want}")
            for frag in frags:
                if frag not in r.stderr:
                    problems.append(f"'{frag}' not in stderr")
            for p in keep:
                if digest(p) != before[p]:
                    problems.append(f"{p} was changed")
            leftovers = [f for f in os.listdir(tmp) if ".tmp" in f]
            if leftovers:
                problems.append(f"temporary files left: {leftovers}")
        except subprocess.TimeoutExpired:
            problems = ["timed out (a hang)"]
            r = None
        if problems:
            failed += 1
            print(f"FAIL {name}: {'; '.join(problems)}\n     stderr: {r.stderr.strip()[:300] if r else ''}")
        else:
            passed += 1
            print(f"ok   {name}: {r.stderr.strip().splitlines()[0][:150] if r.stderr.strip() else ''}")
    # An output named without .npy gets the extension, as numpy's save gives it.
    r = subprocess.run(query + ["--out-indices", os.path.join(tmp, "idx")], capture_output=True, text=True, timeout=120)
    ok = r.returncode == 0 and os.path.exists(os.path.join(tmp, "idx.npy")) and not os.path.exists(os.path.join(tmp, "idx"))
    passed, failed = passed + ok, failed + (not ok)
    print(("ok   " if ok else "FAIL ") + "--out-indices idx writes idx.npy")
    # And the help a user asks for: `nkd COMMAND --help` is that command's, not the global one.
    for cmd in ("info", "build", "query", "render", "trace"):
        r = subprocess.run([nkd, cmd, "--help"], capture_output=True, text=True, timeout=60)
        ok = r.returncode == 0 and r.stdout.startswith(f"usage: nkd {cmd} ") and "commands:" not in r.stdout
        passed, failed = passed + ok, failed + (not ok)
        print(("ok   " if ok else "FAIL ") + f"{cmd} --help: {r.stdout.splitlines()[0] if r.stdout else r.stderr[:100]}")
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
