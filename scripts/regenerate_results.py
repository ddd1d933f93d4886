#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Regenerates every result table and chart in docs/results, in one command.

  build/venv/bin/python3 scripts/regenerate_results.py            # tables and charts from the committed
                                                                  # result files (a minute)
  build/venv/bin/python3 scripts/regenerate_results.py --measure  # rerun every measurement first (hours)
  build/venv/bin/python3 scripts/regenerate_results.py --list     # the plan, nothing run
  ... --only NAME [--only NAME]                                   # some steps (names from --list)

Without --measure, only the steps that write tables from committed JSON run (each study's own
report mode), then the charts. Studies that write their table while they measure (marked
"measure only") are rerun with --measure. Every step is a command of its own, printed before it runs;
the first failure stops the run with its exit code.
"""
import argparse
import os
import subprocess
import sys
import time

from common import ROOT

PY = sys.executable
# (name, command, derived from committed files?, minutes here when measuring)
STEPS = [
    ("core_builders", [PY, "scripts/core_results.py"], False, 20),
    ("depth_study", [PY, "scripts/depth_study.py"], False, 30),
    ("check_study", [PY, "scripts/check_study.py"], False, 30),
    ("policy_study", [PY, "scripts/policy_study.py"], False, 20),
    ("default_study", [PY, "scripts/default_study.py"], False, 30),
    ("neural_nn", [PY, "scripts/neural_results.py", "--task", "nn"], False, 40),
    ("neural_rt", [PY, "scripts/neural_results.py", "--task", "rt"], False, 40),
    ("neural_rt_d6", [PY, "scripts/neural_results.py", "--task", "rt", "--model", "models/rt_sah_d6.nkdm", "--suffix", "_d6"], False, 40),
    ("neural_nn_md", [PY, "scripts/neural_results.py", "--task", "nn", "--md-only"], True, 0),
    ("neural_rt_md", [PY, "scripts/neural_results.py", "--task", "rt", "--md-only"], True, 0),
    ("neural_rt_d6_md", [PY, "scripts/neural_results.py", "--task", "rt", "--model", "models/rt_sah_d6.nkdm", "--suffix", "_d6", "--md-only"], True, 0),
    ("neural_synthetic", [PY, "scripts/synthetic_results.py"], False, 20),
    ("neural_synthetic_md", [PY, "scripts/synthetic_results.py", "--md-only"], True, 0),
    ("capacity_ablation", [PY, "scripts/capacity_ablation.py"], False, 15),
    ("rt_builds", [PY, "scripts/rt_builds.py"], False, 30),
    ("failure_study", [PY, "scripts/failure_study.py"], False, 60),
    ("bench_nn", ["build/bin/nkd_bench_nn", "--model", "models/nn_vvh_d5.nkdm", "--json", "docs/results/bench_nn.json",
                  "--csv", "docs/results/bench_nn.csv"], False, 60),
    ("bench_nn_md", [PY, "scripts/nn_summary.py"], True, 0),
    ("bench_nn_repeat_md", [PY, "scripts/nn_summary.py", "--suffix", "_repeat"], True, 0),
    ("bench_rt", ["build/bin/nkd_bench_rt", "--model", "models/rt_sah_d4.nkdm", "--repeats", "5", "--renders",
                  "docs/results/renders", "--json", "docs/results/bench_rt.json",
                  "--csv", "docs/results/bench_rt.csv"], False, 60),
    ("bench_rt_md", [PY, "scripts/rt_summary.py"], True, 0),
    ("bench_rt_repeat_md", [PY, "scripts/rt_summary.py", "--suffix", "_repeat"], True, 0),
    ("peers", [PY, "bench/bench_peers.py"], False, 90),
    ("python_bench", [PY, "bench/bench_python.py"], False, 60),
    ("training_ablation", [PY, "scripts/training_ablation.py"], True, 0),
    ("training_stability", [PY, "scripts/training_stability.py"], False, 60),
    ("training_stability_md", [PY, "scripts/training_stability.py", "--report"], True, 0),
    ("seed_study_rt", [PY, "scripts/seed_study.py", "--model", "rt_sah_d4"], False, 15),
    ("seed_study_rt_md", [PY, "scripts/seed_study.py", "--model", "rt_sah_d4", "--report"], True, 0),
    ("seed_study_nn", [PY, "scripts/seed_study.py", "--model", "nn_vvh_d5"], False, 80),
    ("seed_study_nn_md", [PY, "scripts/seed_study.py", "--model", "nn_vvh_d5", "--report"], True, 0),
    ("check_density", [PY, "scripts/check_density.py"], False, 12),
    ("check_density_md", [PY, "scripts/check_density.py", "--report"], True, 0),
    ("surface_cost", [PY, "scripts/surface_cost_study.py"], False, 10),
    ("surface_cost_md", [PY, "scripts/surface_cost_study.py", "--report"], True, 0),
    ("surface_model", [PY, "scripts/surface_model_study.py"], False, 35),
    ("surface_model_run2", [PY, "scripts/surface_model_study.py", "--run", "2"], False, 35),
    ("surface_model_md", [PY, "scripts/surface_model_study.py", "--report"], True, 0),
    ("seed_study_svh", [PY, "scripts/surface_seed_study.py"], False, 55),
    ("seed_study_svh_md", [PY, "scripts/surface_seed_study.py", "--report"], True, 0),
    ("leaf_term", [PY, "scripts/leaf_term_fit.py"], False, 25),
    ("leaf_term_md", [PY, "scripts/leaf_term_fit.py", "--report"], True, 0),
    ("leaf_term_rt", [PY, "scripts/leaf_term_fit.py", "--task", "rt"], False, 45),
    ("leaf_term_rt_md", [PY, "scripts/leaf_term_fit.py", "--task", "rt", "--report"], True, 0),
    ("neural_rt_expansion", [PY, "scripts/neural_results.py", "--task", "rt", "--model",
                             "models/ablation/rt_sah_d4_expansion.nkdm", "--suffix", "_expansion"], False, 20),
    ("neural_rt_expansion_md", [PY, "scripts/neural_results.py", "--task", "rt", "--model",
                                "models/ablation/rt_sah_d4_expansion.nkdm", "--suffix", "_expansion", "--md-only"],
     True, 0),
    ("seed_study_rt_small", [PY, "scripts/seed_study.py", "--model", "rt_sah_d4_small"], False, 25),
    ("seed_study_rt_small_md", [PY, "scripts/seed_study.py", "--model", "rt_sah_d4_small", "--report"], True, 0),
    ("rt_check", [PY, "scripts/rt_check_study.py"], False, 30),
    ("rt_check_md", [PY, "scripts/rt_check_study.py", "--report"], True, 0),
    ("leaf_term_models", [PY, "scripts/leaf_term_models.py"], False, 10),
    ("leaf_term_models_md", [PY, "scripts/leaf_term_models.py", "--report"], True, 0),
    ("charts", [PY, "scripts/plot_results.py"], True, 1),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--measure", action="store_true", help="rerun the measurements too (hours on this machine)")
    ap.add_argument("--list", action="store_true", help="print the steps and run nothing")
    ap.add_argument("--only", action="append", help="run only these steps")
    a = ap.parse_args()
    names = {s[0] for s in STEPS}
    for n in a.only or []:
        if n not in names:
            ap.error(f"--only: no step '{n}' (see --list)")
    plan = [s for s in STEPS if (a.measure or s[2]) and (not a.only or s[0] in a.only)]
    if a.list:
        for name, cmd, derived, minutes in STEPS:
            kind = "from committed files" if derived else f"measure only, about {minutes} min"
            print(f"{name:24s} {kind:34s} {' '.join(os.path.relpath(c, ROOT) if c == PY else c for c in cmd)}")
        return 0
    t0 = time.time()
    for name, cmd, _, _ in plan:
        print(f"== {name}: {' '.join(cmd)}", flush=True)
        r = subprocess.run(cmd, cwd=ROOT)
        if r.returncode != 0:
            print(f"regenerate_results: {name} failed (exit {r.returncode})", file=sys.stderr)
            return r.returncode
    print(f"regenerate_results: {len(plan)} steps in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
