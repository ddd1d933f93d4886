#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Every output of the nkd command unchanged to the bit (issue 17): the trees (.nkdt) of every nn
and rt builder on the bundled scene, nkd query's answers and two renders, against the SHA-256 sums
in tests/cli/golden/outputs.json, which were recorded before the refactors of the neural layer (the
per-op units, the level loop) by the binary of commit 6fb3787.

The neural outputs depend on the OpenCL device (its compiled kernels), and the renders on the CPU
(the ray-triangle test takes the FMA path where the CPU has it): these are compared only on a
device of a kind that recorded them (PoCL's CPU devices: the same LLVM target, which implies the
CPU's features), and skipped, with the reason printed, on another. The others must match anywhere.
Device kinds recorded: 'pthread-skylake-avx512' (commit 6fb3787), and 'pthread-haswell' (by the
binary of commit 2c8017f; every one of its outputs, the neural ones and the renders included, equals
the skylake-avx512 recording to the bit).

Usage: golden_outputs.py NKD [--record]   (--record adds or replaces this device kind's outputs)"""
import hashlib
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests/cli/golden/outputs.json"
SCENE = str(ROOT / "data/koala_scan.glb")

# name -> (arguments after the binary, output file suffix, depends on the device kind)
CASES = {
    # --json: its report names the OpenCL device (the output file is the same with or without it).
    "nn_neural_recursive": (["build", SCENE, "--task", "nn", "--builder", "neural", "--json"], ".nkdt", True),
    "nn_neural_greedy": (["build", SCENE, "--task", "nn", "--builder", "neural", "--inference", "greedy"], ".nkdt", True),
    "nn_neural_no_check": (["build", SCENE, "--task", "nn", "--builder", "neural", "--check", "0"], ".nkdt", True),
    "nn_greedy": (["build", SCENE, "--task", "nn", "--builder", "greedy"], ".nkdt", False),
    "nn_oracle": (["build", SCENE, "--task", "nn", "--builder", "oracle", "--depth", "3", "--points", "200000"],
                  ".nkdt", False),
    "nn_full": (["build", SCENE, "--task", "nn", "--builder", "full"], ".nkdt", False),
    "rt_neural": (["build", SCENE, "--task", "rt", "--builder", "neural"], ".nkdt", True),
    "rt_greedy": (["build", SCENE, "--task", "rt", "--builder", "greedy"], ".nkdt", False),
    "query_neural_knn4": (["query", SCENE, "--k", "4", "--num-queries", "5000"], ".npy", True),
    "render_neural": (["render", SCENE, "--width", "48", "--height", "32", "--paths", "1", "--bounces", "2"], ".png",
                      True),
    "render_full": (["render", SCENE, "--builder", "full", "--width", "48", "--height", "32", "--paths", "1",
                     "--bounces", "2"], ".png", True),
}


def out_flag(args):
    return ["--out-indices"] if args[0] == "query" else ["--out"]


def run(nkd, tmp, name):
    """(SHA-256 of the output, the command's stdout)."""
    args, suffix, _ = CASES[name]
    out = pathlib.Path(tmp) / (name + suffix)
    cmd = [nkd] + args + out_flag(args) + [str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise SystemExit(f"{name}: {' '.join(cmd)} exited {r.returncode}: {r.stderr.strip()[-400:]}")
    digest = hashlib.sha256(out.read_bytes()).hexdigest()
    if args[0] == "query":  # the distances too
        d = out.with_name(name + "_d.npy")
        subprocess.run(cmd + ["--out-dists", str(d)], capture_output=True, check=True, timeout=600)
        digest += ":" + hashlib.sha256(d.read_bytes()).hexdigest()
    return digest, r.stdout


def device_kind(name):
    # "pthread-<LLVM target>-<CPU brand>": the brand (which has spaces) does not change the code.
    head, _, tail = name.rpartition("-")
    return head if name.startswith("pthread-") and " " in tail else name


def main():
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    nkd, record = sys.argv[1], "--record" in sys.argv[2:]
    with tempfile.TemporaryDirectory() as tmp:
        runs = {name: run(nkd, tmp, name) for name in CASES}
    got = {name: digest for name, (digest, _) in runs.items()}
    device = json.loads(runs["nn_neural_recursive"][1]).get("neural", {}).get("device", "")
    # {"devices": {kind: {"device": name, "sha256": {...}}}}; the device-independent outputs of every
    # kind must agree.
    data = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {"devices": {}}
    kind = device_kind(device)
    if record:
        data["devices"][kind] = {"device": device, "sha256": got}
        GOLDEN.write_text(json.dumps(data, indent=2) + "\n")
        print(f"recorded {len(got)} outputs on '{device}' to {GOLDEN}")
        return 0
    any_kind = next(iter(data["devices"].values()))
    want = data["devices"].get(kind)
    bad, skipped = [], []
    for name, (_, _, machine) in CASES.items():
        if machine and want is None:
            skipped.append(name)
        elif got[name] != (want or any_kind)["sha256"].get(name):
            bad.append(name)
    recorded = (want or any_kind)["sha256"]
    for name in bad:
        print(f"CHANGED {name}: {got[name][:16]}... recorded {recorded.get(name, 'nothing')[:16]}...")
    if skipped:
        kinds = ", ".join(f"'{k}'" for k in data["devices"])
        print(f"skipped {len(skipped)} device-dependent outputs: recorded on {kinds}, this device is '{device}'")
    print(f"{len(CASES) - len(bad) - len(skipped)} of {len(CASES)} outputs equal to the recorded ones")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
