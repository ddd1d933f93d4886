#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""How the nn check's subsample misjudges tops, and whether pricing its trees as the full set's
helps (issue 20: the check's bias). Per case (each shared scene at 1M and 2M surface samples, and
1M-point synthetic sets made to be hard: Gaussian blobs, heavy tails, clusters, an anisotropic
cloud, a torus, a teapot in a stadium), per nn model (the shipped one and the two seed-study
retrains), the final VVH cost over the greedy builder's on all points of `nkd build --builder
neural` with the check on 8192 points priced 'sample' (its greedy trees as they stand, the
default before 2026-12-24) and 'expansion' (split as full-size nodes, leaves at their fitted
expansion cost; the default since), the latter also on 16384, 32768 and n/32 points (within
8K-32K), and with the check on every point ('exact': the best pruning of that top, what a perfect check would
keep), beside each check's own estimate. Writes docs/results/check_density.{json,md}.

  build/venv/bin/python3 scripts/check_density.py [--models ...] [--counts 1000000,2000000]
      [--only 'expansion n/32,...']   (only those checks, merged into the committed .json)
"""
import json
import os
import statistics
import tempfile

import numpy as np

from common import md_table, nkd_build, scene_files, study_parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS = {"shipped": "models/nn_vvh_d5.nkdm",
          "seed 2": "docs/results/training/seeds/nn_vvh_d5_seed2.nkdm",
          "seed 3": "docs/results/training/seeds/nn_vvh_d5_seed3.nkdm"}
# (pricing, check points): the old default, the default (the expansion pricing at its size), 2x and
# 4x it, and n/32 of the case's points within 8K-32K (a check a fixed share of the build).
CHECKS = (("sample", 8192), ("expansion", 8192), ("expansion", 16384), ("expansion", 32768), ("expansion", "n/32"))


def label(pricing, points):
    return f"{pricing} {points}" if isinstance(points, str) else f"{pricing} {points // 1024}K"


def check_points(points, n):
    return min(max(n // 32, 8192), 32768) if points == "n/32" else points


LABELS = [label(*c) for c in CHECKS] + ["exact"]


def synthetic(n, seed=11):
    rng = np.random.default_rng(seed)
    out = {f"gaussian blob {i + 1}": rng.normal(0.5, 0.1, (n, 3)) for i in range(3)}
    out["student t (3 dof)"] = rng.standard_t(3, (n, 3))
    centres = rng.uniform(0, 1, (20, 3))
    out["20 clusters"] = np.concatenate([rng.normal(c, 0.02, (n // 20, 3)) for c in centres])
    out["anisotropic gaussian"] = rng.normal(0, 1, (n, 3)) * np.array([1, 0.2, 0.05])
    u = rng.uniform(0, 2 * np.pi, (n, 2))
    out["torus"] = np.stack([(1 + 0.3 * np.cos(u[:, 1])) * np.cos(u[:, 0]),
                             (1 + 0.3 * np.cos(u[:, 1])) * np.sin(u[:, 0]), 0.3 * np.sin(u[:, 1])], 1)
    k = int(0.95 * n)
    out["teapot in a stadium"] = np.concatenate([rng.normal(0, 0.01, (k, 3)), rng.uniform(-1, 1, (n - k, 3))])
    return {name: p.astype(np.float32) for name, p in out.items()}


def ratio_row(nkd, src, models, full_cost, n, only):
    row = {}
    for mname, mpath in models.items():
        for pricing, points in CHECKS:
            if only and label(pricing, points) not in only:
                continue
            r = nkd_build(nkd, src + ["--task", "nn", "--builder", "neural", "--model", mpath,
                                      "--check-pricing", pricing, "--check", str(check_points(points, n))])
            c = r["check"]
            row[f"{mname}: {label(pricing, points)}"] = {"final": r["final"]["cost"] / full_cost,
                                         "estimate": c["cost_kept"] / c["cost_greedy"] if c["cost_greedy"] else 1.0,
                                         "ms_check": r["ms"]["check"]}
        if only and "exact" not in only:
            continue
        r = nkd_build(nkd, src + ["--task", "nn", "--builder", "neural", "--model", mpath, "--check", str(n)])
        row[f"{mname}: exact"] = {"final": r["final"]["cost"] / full_cost, "estimate": r["final"]["cost"] / full_cost,
                                 "ms_check": r["ms"]["check"]}
    return row


def summary(rows, key):
    v = [r["ratios"][key]["final"] for r in rows]
    err = [r["ratios"][key]["final"] - r["ratios"][key]["estimate"] for r in rows]
    return {"mean": statistics.mean(v), "median": statistics.median(v), "max": max(v),
            "ms_check": statistics.median(r["ratios"][key]["ms_check"] for r in rows),
            "bias": statistics.mean(err), "abs_error": statistics.mean(abs(x) for x in err),
            "above_1": sum(x > 1.0001 for x in v), "above_1.02": sum(x > 1.02 for x in v), "cases": len(v)}


def table(header, rows):
    return "\n".join(md_table(header, rows)) + "\n"


def write_md(path, rows, keys, models):
    sums = {k: summary(rows, k) for k in keys}
    with open(path, "w") as o:
        o.write("# The nn check on a subsample: how far it misjudges, and pricing its trees as the full set's\n\n"
                "Generated by `build/venv/bin/python3 scripts/check_density.py` (2-core VM, PoCL CPU). Final VVH cost "
                "of `nkd build --builder neural` over the greedy builder's on all points (fast search, bucket 16), "
                "the check on 8192 (8K) points priced `--check-pricing sample` (the default before 2026-12-24) or "
                "`expansion` (its greedy trees split as full-size nodes and their leaves priced at the fitted "
                "expansion cost of the points they stand for, check.h; the default since), the latter also on "
                "16384 (16K), 32768 (32K) and n/32 of the points within 8K-32K (31250 at 1M, 32768 at 2M), and "
                "'exact', the check on every point (the best pruning of the same top, at the cost in the last column). In brackets each check's own "
                "estimate of the same ratio (kept / greedy on its points). Costs are deterministic; one run; the "
                "check's milliseconds are medians over the cases.\n\n")
        o.write("## Summary over all cases\n\n")
        o.write(table(["model, check", "mean", "median", "worst", "above 1.00", "above 1.02",
                       "estimate's bias (final - estimate)", "its mean abs. error", "check ms"],
                      [[k, f"{s['mean']:.4f}", f"{s['median']:.4f}", f"{s['max']:.4f}",
                        f"{s['above_1']} of {s['cases']}", f"{s['above_1.02']} of {s['cases']}",
                        f"{s['bias']:+.4f}", f"{s['abs_error']:.4f}", f"{s['ms_check']:.0f}"]
                       for k, s in sums.items()]))
        o.write("\n## Per case\n\n")
        for m in models:
            o.write(f"### {m}\n\n")
            ks = [f"{m}: {c}" for c in LABELS]
            o.write(table(["case"] + LABELS,
                             [[r["case"]] + [f"{r['ratios'][k]['final']:.3f} ({r['ratios'][k]['estimate']:.3f})"
                                             for k in ks] for r in rows]))
            o.write("\n")
        o.write("## What it shows\n\n")
        for m in models:
            a, e = sums[f"{m}: sample 8K"], sums[f"{m}: exact"]
            o.write(f"- {m}: " + "; ".join(
                f"'{c}' mean {sums[f'{m}: {c}']['mean']:.4f}, worst {sums[f'{m}: {c}']['max']:.3f}, above 1.02 on "
                f"{sums[f'{m}: {c}']['above_1.02']} of {a['cases']}, check {sums[f'{m}: {c}']['ms_check']:.0f} ms"
                for c in LABELS) + ".\n")
        bias = {c: statistics.mean(sums[f"{m}: {c}"]["bias"] for m in models) for c in LABELS[:-1]}
        err = {c: statistics.mean(sums[f"{m}: {c}"]["abs_error"] for m in models) for c in LABELS[:-1]}
        o.write(f"- The 'sample 8K' estimate is biased low (final minus estimate {bias['sample 8K']:+.3f} on average, "
                f"mean error {err['sample 8K']:.3f}): it scores a gain on nearly every case. Pricing as the full "
                f"set's removes most of the bias ({bias['expansion 8K']:+.3f}, mean error {err['expansion 8K']:.3f}; "
                f"on 32K points {bias['expansion 32K']:+.3f}, {err['expansion 32K']:.3f}): its estimates lie near "
                "the diagonal of the chart. What is left is noise of a few per cent, as large as the gains it "
                "judges, so the checked build can still end above the greedy builder; only the check on every "
                "point never does (it can always prune the root). The gap to 'exact' is what a better check "
                "could win.\n")
        labels = [c for c in LABELS[:-1] if all(f"{m}: {c}" in sums for m in models)]
        sh = {c: sums[f"shipped: {c}"] for c in labels if f"shipped: {c}" in sums}
        best = min(sh, key=lambda c: (sh[c]["max"], sh[c]["mean"])) if sh else None
        over = {c: (sum(sums[f"{m}: {c}"]["above_1.02"] for m in models), sum(sums[f"{m}: {c}"]["cases"] for m in models),
                    max(sums[f"{m}: {c}"]["max"] for m in models)) for c in labels}
        o.write("- All models together, cases above 1.02 and the worst: " +
                "; ".join(f"'{c}' {k} of {t}, {w:.3f}" for c, (k, t, w) in over.items()) + ".\n")
        if best:
            o.write(f"- By the worst case for the shipped model, '{best}' is the best. But 'expansion n/32' (31250 "
                    "points at 1M, the same 32768 at 2M) differs from it only by the subsample, and its tails are "
                    "the others': how many cases land above 1.02 is noise at these sizes, not a gain from more "
                    "points. The means move by a few thousandths for 2-5x the check's time. nkd's default since "
                    "2026-12-24 is therefore 'expansion 8K' (before: 'sample 8K', `--check-pricing sample`); "
                    "`--check N` buys the larger checks. Chart: `check_density.png` (estimate against "
                    "outcome).\n")


def main():
    ap = study_parser(__doc__)
    ap.add_argument("--counts", default="1000000,2000000", help="surface samples per shared scene")
    ap.add_argument("--synthetic", type=int, default=1000000, help="points per synthetic set (0: none)")
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--report", action="store_true", help="rewrite the .md from the committed .json")
    ap.add_argument("--only", default="", help="comma-separated checks (their labels) to run, merged into the .json")
    a = ap.parse_args()
    if a.report:
        rows = json.load(open(os.path.join(a.out, "check_density.json")))["rows"]
        keys = list(rows[0]["ratios"])
        write_md(os.path.join(a.out, "check_density.md"), rows, keys, list(dict.fromkeys(k.split(": ")[0] for k in keys)))
        return
    models = {m: os.path.join(ROOT, MODELS[m]) for m in a.models.split(",")}
    only = set(x for x in a.only.split(",") if x)
    if only - set(LABELS):
        raise SystemExit(f"--only: {', '.join(sorted(only - set(LABELS)))} not among {', '.join(LABELS)}")
    kept = {r["case"]: r for r in json.load(open(os.path.join(a.out, "check_density.json")))["rows"]} if only else {}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cases = []
        for n in (int(x) for x in a.counts.split(",") if x):
            cases += [(f"{f} ({n // 1000}K)", [os.path.join(a.scenes, f), "--points", str(n)], n)
                      for f in scene_files(a.scenes)]
        if a.synthetic:
            for name, p in synthetic(a.synthetic).items():
                path = os.path.join(tmp, name.replace(" ", "_").replace("(", "").replace(")", "") + ".npy")
                np.save(path, p)
                cases.append((name, ["--points-file", path], len(p)))
        for name, src, n in cases:
            full = nkd_build(a.nkd, src + ["--task", "nn", "--builder", "full"])["final"]["cost"]
            row = {"case": name, "ratios": {**kept.get(name, {}).get("ratios", {}),
                                            **ratio_row(a.nkd, src, models, full, n, only)}}
            row["ratios"] = {f"{m}: {c}": row["ratios"][f"{m}: {c}"] for m in models for c in LABELS
                             if f"{m}: {c}" in row["ratios"]}
            rows.append(row)
            print(name + ": " + " ".join(f"{k} {v['final']:.3f}" for k, v in row["ratios"].items()), flush=True)
    keys = list(rows[0]["ratios"])
    json.dump({"rows": rows, "summary": {k: summary(rows, k) for k in keys}},
              open(os.path.join(a.out, "check_density.json"), "w"), indent=1)
    write_md(os.path.join(a.out, "check_density.md"), rows, keys, list(models))


if __name__ == "__main__":
    main()
