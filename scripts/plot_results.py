#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Draws every chart from the committed result files in docs/results (one command):
  python3 scripts/plot_results.py [--results docs/results]
Needs matplotlib (pip install matplotlib). Charts whose result file is missing are skipped."""
import argparse, csv, json, os, sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

from seed_study import RECIPES  # the shipped recipes: where a fine-tune's steps begin

MACHINE = "2-core shared VM, PoCL 3.1 CPU device"


def save_figure(fig, res, name, title):
    """Titles the figure (the machine is in every title), lays it out and writes res/name as PNG."""
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(os.path.join(res, name), dpi=110)
    plt.close(fig)


def label_axes(ax, xlabel, ylabel, title, logx=True, logy=True, fontsize=9):
    """Scales, labels, title and grid of one chart panel."""
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=fontsize)
    ax.grid(True, which="both", lw=0.3)


def load_result(res, name):
    """The JSON result file res/name, or None where it is missing (its chart is then skipped)."""
    p = os.path.join(res, name)
    return json.load(open(p)) if os.path.exists(p) else None


def short(s):
    return s.replace(".glb", "").replace("_terrain", "").replace("iceland_", "ice_")


def core(res):
    doc = load_result(res, "core_builders.json")
    if doc is None:
        return
    rows = doc["rows"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, task in zip(axes, ("nn", "rt")):
        for key, mark, label in (("greedy", "o", "greedy top d4 + greedy expansion"),
                                 ("oracle", "s", "oracle top d4 + greedy expansion"),
                                 ("full", "^", "greedy on all primitives")):
            xs, ys = [], []
            for r in rows:
                if r["task"] != task:
                    continue
                base = r["full"]["final"]["cost"]
                xs.append(r[key]["ms"]["build"])
                ys.append(r[key]["final"]["cost"] / base)
            ax.scatter(xs, ys, marker=mark, label=label)
        label_axes(ax, "build time [ms] (top + populate + expand)", "final cost / greedy-on-all cost",
                   f"{task}: {'VVH' if task == 'nn' else 'SAH'} cost against build time", logy=False, fontsize=11)
        ax.axhline(1, color="gray", lw=0.5)
        ax.legend(fontsize=8)
    save_figure(fig, res, "core_cost_vs_build.png", f"Core builders on the 10 shared scenes ({MACHINE})")


def training(res):
    d = os.path.join(res, "training")
    if not os.path.isdir(d):
        return
    for f in sorted(os.listdir(d)):
        if not f.endswith(".csv"):
            continue
        steps, loss = [], []
        for row in csv.DictReader(open(os.path.join(d, f))):
            steps.append(int(row["step"]))
            loss.append(float(row["loss_tree"]) + float(row["loss_bound"]))
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        ax[0].plot(steps, loss, lw=0.6)
        w = 25
        if len(loss) > w:
            sm = [sum(loss[i - w:i]) / w for i in range(w, len(loss) + 1)]
            ax[0].plot(steps[w - 1:], sm, lw=1.5, label=f"mean of {w}")
            ax[0].legend()
        ax[0].set_xlabel("step")
        ax[0].set_ylabel("training loss (Eq. 11)")
        ax[0].set_yscale("log")
        # The validation history: a full one beside the log, else the run's sidecar beside it or in models/.
        v, machine = None, MACHINE
        for path, key in ((os.path.join(d, f.replace(".csv", "_validation.json")), None),
                          (os.path.join(d, f.replace(".csv", ".json")), "validation"),
                          (os.path.join("models", f.replace(".csv", ".nkdm.json")), "validation")):
            if os.path.exists(path):
                v = json.load(open(path))
                if key and "pthread" in v.get("device", "") and "AMD" in v["device"]:
                    machine = "2-core AMD EPYC VM, PoCL 3.1 CPU device"  # the run's own device
                v = v[key] if key else v
                break
        if v:
            ax[1].plot([x["step"] for x in v], [x["ratio"] for x in v], marker="o")
            ax[1].axhline(1, color="gray", lw=0.5)
            ax[1].set_xlabel("step")
            ax[1].set_ylabel("test cost: neural / greedy top tree")
        stem = f.replace(".csv", "")
        save_figure(fig, res, f"training_{stem}.png", f"Training {stem} ({machine})")


def nn_bench(res):
    doc = load_result(res, "bench_nn.json")
    if doc is None:
        return
    sc = doc["scenes"]
    fig, ax = plt.subplots(1, 3, figsize=(18, 5), gridspec_kw={"width_ratios": [1, 1, 1.3]})
    for s in sc:
        h, g = s["hybrid"], s["greedy"]
        hb = h["build_ms"]["top"] + h["build_ms"].get("check", 0) + h["build_ms"]["populate"] + h["build_ms"]["expand"]
        ax[0].plot([g["build_ms"], hb], [g["queries"]["knn1_ms"], h["queries"]["knn1_ms"]], "-", color="gray", lw=0.5)
        ax[0].scatter([g["build_ms"]], [g["queries"]["knn1_ms"]], marker="^", color="C0")
        ax[0].scatter([hb], [h["queries"]["knn1_ms"]], marker="o", color="C1")
        ax[0].annotate(short(s["scene"]), (hb, h["queries"]["knn1_ms"]), fontsize=6)
    ax[0].scatter([], [], marker="^", color="C0", label="greedy on all points")
    ax[0].scatter([], [], marker="o", color="C1", label="top tree + parallel expansion")
    ax[0].set_xlabel("build time [ms]")
    ax[0].set_ylabel("1-NN time per batch [ms], one thread")
    ax[0].set_title("Query time against build time")
    ax[0].legend(fontsize=8)
    for i, s in enumerate(sc):
        curve = [c for c in s["flann_randomized_4trees"] if "checks" in c]
        ax[1].plot([c["qps"] for c in curve], [c["recall"] for c in curve], marker=".", color=f"C{i % 10}", lw=0.7)
        t = s["throughput_1nn_qps"]
        ax[1].scatter([t["hybrid"]], [1.0], marker="o", color=f"C{i % 10}")
        ax[1].scatter([t["flann_exact"]], [1.0], marker="x", color=f"C{i % 10}")
        ax[1].scatter([t["nanoflann"]], [1.0], marker="+", color=f"C{i % 10}")
    ax[1].set_xscale("log")
    ax[1].set_xlabel("1-NN queries per second, one thread")
    ax[1].set_ylabel("recall@1")
    ax[1].set_title("Recall against throughput: FLANN randomized (lines), exact: ours o, FLANN x, nanoflann +")
    ax[1].title.set_fontsize(8)
    # Exact 1-NN throughput per scene; ours sorts each batch spatially inside the timed call, the
    # others are timed on the input order and on ours (their sort untimed).
    kinds = [("hybrid", "ours, hybrid tree (batch in spatial order)"), ("hybrid_input_order", "ours, hybrid tree, unsorted"),
             ("greedy", "ours, greedy tree"),
             ("flann_exact", "FLANN exact, input order"), ("flann_exact_same_order", "FLANN exact, our order"),
             ("nanoflann", "nanoflann, input order"), ("nanoflann_same_order", "nanoflann, our order")]
    kinds = [k for k in kinds if all(k[0] in s["throughput_1nn_qps"] for s in sc)]
    w = 0.8 / len(kinds)
    for k, (key, label) in enumerate(kinds):
        ax[2].bar([i + k * w for i in range(len(sc))], [s["throughput_1nn_qps"][key] / 1e6 for s in sc], w, label=label)
    ax[2].set_xticks([i + 0.4 - w / 2 for i in range(len(sc))])
    ax[2].set_xticklabels([short(s["scene"]) for s in sc], rotation=35, ha="right", fontsize=7)
    ax[2].set_ylabel("exact 1-NN, M queries/s, one thread")
    ax[2].set_title("Exact 1-NN throughput (median of batches)")
    top = max(s["throughput_1nn_qps"][k] for s in sc for k, _ in kinds) / 1e6
    ax[2].set_ylim(0, top * 1.4)
    ax[2].legend(fontsize=7, ncol=2, loc="upper center")
    save_figure(fig, res, "nn_queries.png", f"Nearest neighbours, 1M surface samples per scene ({MACHINE})")
    # Paper Fig. 4: query time of the hybrid relative to the greedy tree, per scene and query kind.
    orders = [("ratio_hybrid_over_greedy", "spatial order")]
    if all("ratio_hybrid_over_greedy_input_order" in s for s in sc):
        orders.append(("ratio_hybrid_over_greedy_input_order", "input order"))
    fig, axes = plt.subplots(1, len(orders), figsize=(7 * len(orders), 4.5), squeeze=False)
    for ax, (key, title) in zip(axes[0], orders):
        for k, (q, label) in enumerate([("locate", "point location"), ("knn1", "1-NN"), ("radius", "radius r = 1e-4")]):
            ax.bar([i + k * 0.27 for i in range(len(sc))], [s[key][q] - 1 for s in sc], 0.27, bottom=1.0, label=label)
        ax.axhline(1.0, color="red", lw=1)
        ax.set_xticks([i + 0.27 for i in range(len(sc))])
        ax.set_xticklabels([short(s["scene"]) for s in sc], rotation=35, ha="right", fontsize=7)
        lo = min(s[key][q] for s in sc for q in ("locate", "knn1", "radius"))
        hi = max(s[key][q] for s in sc for q in ("locate", "knn1", "radius"))
        ax.set_ylim(min(0.9, lo - 0.02), max(1.1, hi + 0.02))
        ax.set_ylabel("hybrid / greedy time (median of batches)")
        ax.set_title(f"Queries in {title}")
        ax.legend(fontsize=7)
    c = doc["config"]
    save_figure(fig, res, "nn_hybrid_vs_greedy.png",
                f"Hybrid against the greedy k-d tree (below 1: hybrid faster), {c['points']:,} points, "
                f"{c['batches']} batches of {c['queries']:,} queries, one thread ({MACHINE})")


def depth_study(res):
    d = load_result(res, "depth_study.json")
    if d is None:
        return
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, task in zip(axes, ("nn", "rt")):
        for s in d["sizes"]:
            ys = []
            for dep in d["depths"]:
                rs = [r for r in d["rows"] if r["task"] == task and r["depth"] == dep]
                ys.append(sum(r[str(s)] for r in rs) / sum(r["all"] for r in rs))
            ax.plot(d["depths"], ys, marker="o", label=f"{s} samples")
        ax.axhline(1, color="red", lw=1, label="all primitives")
        ax.set_xlabel("top-tree depth")
        ax.set_ylabel("mean cost / mean cost on all primitives")
        ax.set_title(f"{task} ({'VVH' if task == 'nn' else 'SAH'})")
        ax.legend(fontsize=8)
    save_figure(fig, res, "depth_study.png",
                f"Fig. 3 on the shared scenes: greedy top trees from samples ({MACHINE})")


def rt_bench(res):
    doc = load_result(res, "bench_rt.json")
    if doc is None:
        return
    sc = doc["scenes"]
    names = [short(s["scene"]) for s in sc]
    top = "neural" if any("neural_high" in s["bvhs"] for s in sc) else "greedy"
    fig, ax = plt.subplots(1, 3, figsize=(16, 5))
    x = range(len(sc))
    for k, (q, kind) in enumerate((("high", "primary"), ("high", "diffuse"), ("medium", "primary"), ("medium", "diffuse"))):
        ys = [s["hybrid_over_baseline"][f"{top}_{q}"][kind] for s in sc]
        ax[0].plot(x, ys, marker="os^v"[k], lw=0.8, label=f"{q}, {kind}")
    ax[0].axhline(1, color="red", lw=1)
    ax[0].set_xticks(list(x))
    ax[0].set_xticklabels(names, rotation=60, fontsize=7)
    ax[0].set_ylabel(f"ray time, hybrid ({top} top) / Embree build of the whole scene")
    ax[0].set_title("Fig. 5: hybrid against baseline (same layout and traversal)", fontsize=9)
    ax[0].legend(fontsize=7)
    for i, s in enumerate(sc):
        b = s["bvhs"]
        for key, mark in (("full_high", "^"), (f"{top}_high", "o"), ("full_medium", "v"), (f"{top}_medium", "s")):
            if key not in b:
                continue
            ax[1].scatter([b[key]["ms_build"]], [b[key]["diffuse_ms"] / s["rays"]["diffuse"] * 1e3], marker=mark,
                          color=f"C{i % 10}", s=18)
        ax[1].annotate(names[i], (b["full_high"]["ms_build"], b["full_high"]["diffuse_ms"] / s["rays"]["diffuse"] * 1e3),
                       fontsize=6)
    for key, mark in (("Embree high, whole scene", "^"), (f"hybrid {top}, high", "o"), ("Embree medium, whole scene", "v"),
                      (f"hybrid {top}, medium", "s")):
        ax[1].scatter([], [], marker=mark, color="gray", label=key)
    ax[1].set_xscale("log")
    ax[1].set_xlabel("build time [ms] (all threads)")
    ax[1].set_ylabel("diffuse ray time [us per ray], one thread")
    ax[1].set_title("Ray time against build time", fontsize=9)
    ax[1].legend(fontsize=7)
    ours = [1e-3 * (s["rays"]["primary"] + s["rays"]["diffuse"]) /
            (s["bvhs"]["full_high"]["primary_ms"] + s["bvhs"]["full_high"]["diffuse_ms"]) for s in sc]
    emb = [1e-3 * (s["rays"]["primary"] + s["rays"]["diffuse"]) /
           (s["embree_rtcIntersect1"]["primary_ms"] + s["embree_rtcIntersect1"]["diffuse_ms"]) for s in sc]
    ax[2].bar([i - 0.2 for i in x], emb, width=0.4, label="Embree rtcIntersect1 (its own BVH)")
    ax[2].bar([i + 0.2 for i in x], ours, width=0.4, label="ours (same rays, Embree HIGH build in our layout)")
    ax[2].set_xticks(list(x))
    ax[2].set_xticklabels(names, rotation=60, fontsize=7)
    ax[2].set_ylabel("M rays / s, one thread (primary + diffuse)")
    ax[2].set_title("Throughput against Embree", fontsize=9)
    ax[2].legend(fontsize=7)
    save_figure(fig, res, "rt_rays.png", f"Ray tracing ({MACHINE})")


def capacity(res):
    doc = load_result(res, "capacity_ablation.json")
    if doc is None:
        return
    rows = doc["rows"]
    most = max(r["steps"] for r in rows)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for i, r in enumerate(rows):
        label = r["name"] if r["steps"] == most else f"{r['name']} ({r['steps']} steps, {r['train_wall_s'] / 60:.0f} min)"
        c = f"C{i}"
        ax[0].scatter([r["parameters"]], [r["test_cost_ratio"]], s=30, color=c, label="last step" if i == 0 else None)
        at200 = r.get("test_cost_ratio_200")
        if at200:
            ax[0].scatter([r["parameters"]], [at200], s=30, facecolors="none", edgecolors=c,
                          label="step 200 (equal steps)" if i == 0 else None)
            ax[0].plot([r["parameters"]] * 2, [at200, r["test_cost_ratio"]], color=c, lw=0.8)
        ax[0].annotate(label, (r["parameters"], r["test_cost_ratio"]), fontsize=8, ha="right" if r["steps"] != most else "left")
        ax[1].scatter([r["parameters"]], [r["ms_inference"]], s=30)
        ax[1].annotate(r["name"], (r["parameters"], r["ms_inference"]), fontsize=8)
    for a in ax:
        a.set_xscale("log")
        a.set_xlabel("parameters (all levels)")
    ax[0].axhline(1, color="red", lw=1, label="greedy top tree")
    ax[0].set_ylabel("held-out test cost / greedy top")
    ax[0].legend(fontsize=8)
    ax[1].set_ylabel("inference of the top tree [ms]")
    ax[1].set_yscale("log")
    save_figure(fig, res, "capacity_ablation.png",
                f"Capacity ablation: VVH, depth 3, {most:,} steps each unless marked ({MACHINE})")


def neural(res):
    """Per scene, the final cost of each top over the greedy top's (same samples, same pipeline),
    and that ratio against the time of building the top (inference, or the greedy top)."""
    for name in sorted(os.listdir(res)):
        if not (name.startswith("neural_nn") or name.startswith("neural_rt")) or not name.endswith(".json"):
            continue
        d = json.load(open(os.path.join(res, name)))
        task = d["task"]
        rows = d["rows"]
        kinds = [("neural_greedy", "neural, greedy inference"), ("neural_recursive", "neural, recursive inference")]
        if all("neural_checked" in r for r in rows):
            pruned = all("pruned" in r["neural_checked"]["check"] for r in rows)  # else the former check
            default = "nkd default" if task == "nn" else f"--check {rows[0]['neural_checked']['check']['points']}, opt-in"
            kinds.append(("neural_checked", f"neural recursive, checked: pruned ({default})" if pruned
                          else "neural recursive, checked against the greedy top (former check)"))
        if all("greedy_checked" in r for r in rows):
            kinds.append(("greedy_checked", "greedy top, checked the same way"))
        kinds += [("full", "greedy builder on all primitives")]
        fig, ax = plt.subplots(1, 2, figsize=(14, 4.8), gridspec_kw={"width_ratios": [2, 1]})
        w = 0.8 / (len(kinds) + 1)
        xs = range(len(rows))
        for k, (key, label) in enumerate(kinds):
            ys = [r[key]["final"]["cost"] / r["greedy"]["final"]["cost"] for r in rows]
            ax[0].bar([x + k * w for x in xs], ys, w, label=label)
        orc = [r.get("oracle_d4", {}).get("final", {}).get("cost", float("nan")) / r["greedy"]["final"]["cost"] for r in rows]
        ax[0].bar([x + len(kinds) * w for x in xs], orc, w, label="oracle top d4", color="gray")
        ax[0].set_xticks([x + 0.4 - w / 2 for x in xs])
        ax[0].set_xticklabels([short(r["scene"]) + (" *" if r["held_out"] else "") for r in rows], rotation=35,
                              ha="right", fontsize=8)
        ax[0].axhline(1, color="black", lw=0.8)
        ax[0].axhline(1.02, color="red", lw=0.8, ls="--", label="issue 4 bound (1.02)")
        lo = min(min(min(r[k]["final"]["cost"] / r["greedy"]["final"]["cost"] for r in rows) for k, _ in kinds),
                 min((x for x in orc if x == x), default=1.0))
        ax[0].set_ylim(min(0.9, lo - 0.02), 1.15)
        ax[0].set_ylabel("final cost / greedy-top final cost")
        ax[0].legend(fontsize=7, ncol=2)
        ax[0].set_title(f"{task} ({'VVH' if task == 'nn' else 'SAH'}, depth {d['depth']}), * held out")
        for key, label, mark in (("neural_greedy", "greedy inference", "o"), ("neural_recursive", "recursive inference", "s")):
            ax[1].scatter([r[key]["neural"]["ms_inference"] for r in rows],
                          [r[key]["final"]["cost"] / r["greedy"]["final"]["cost"] for r in rows], marker=mark, label=label)
        if all("neural_checked" in r for r in rows):
            ax[1].scatter([r["neural_checked"]["neural"]["ms_inference"] + r["neural_checked"]["ms"]["check"] for r in rows],
                          [r["neural_checked"]["final"]["cost"] / r["greedy"]["final"]["cost"] for r in rows], marker="D",
                          label="recursive inference + check")
        ax[1].scatter([r["greedy"]["ms"]["top"] for r in rows], [1.0] * len(rows), marker="^", label="greedy top")
        ax[1].set_xscale("log")
        ax[1].axhline(1, color="black", lw=0.8)
        ax[1].set_xlabel("top-tree build [ms] (inference and check, or the greedy top)")
        ax[1].set_ylabel("final cost / greedy-top final cost")
        ax[1].legend(fontsize=7)
        ax[1].set_title("cost against top build time")
        save_figure(fig, res, name.replace(".json", ".png"), f"Neural top trees, {d['model']} ({MACHINE})")



PEER_STYLE = {"nkd_neural": ("o", "C0", "nkd default (neural hybrid)"), "nkd_greedy": ("v", "C9", "nkd greedy hybrid"),
              "nkd_full": ("s", "C2", "nkd greedy, all points (fast)"),
              "nkd_full_exact": ("D", "C7", "nkd greedy, exact sweeps"), "nkd_binned": ("P", "C8", "nkd binned"),
              "pykdtree": ("^", "C1", "pykdtree"), "scipy_ckdtree": ("<", "C4", "scipy cKDTree"),
              "flann": (">", "C3", "FLANN single tree"), "nanoflann": ("X", "C5", "nanoflann")}


def peers(res, suffix=""):
    """Build time against 1-NN time per scene family (Pareto), and build time against N (log-log)."""
    d = load_result(res, f"peers{suffix}.json")
    if d is None:
        return
    sets = d["sets"]
    fams = []
    for s in sets:
        f = "synthetic" if s["family"].startswith("synthetic") else "shared scenes (1M surface samples)"
        if f not in fams:
            fams.append(f)
    fig, axes = plt.subplots(1, len(fams) + 1, figsize=(6 * (len(fams) + 1), 5.2))
    q = "100000"
    for ax, fam in zip(axes, fams):
        for tool, (mark, col, label) in PEER_STYLE.items():
            xs, ys = [], []
            for s in sets:
                in_fam = s["family"].startswith("synthetic") == (fam == "synthetic")
                if in_fam and tool in s["tools"] and (fam != "synthetic" or s["points"] == 1000000):
                    xs.append(s["tools"][tool]["build_ms"])
                    ys.append(s["tools"][tool]["knn1_ms"][q])
            if xs:
                ax.scatter(xs, ys, marker=mark, color=col, label=label, alpha=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("build time [ms]")
        ax.set_ylabel("100K exact 1-NN queries [ms]")
        ax.set_title(fam + ("" if fam != "synthetic" else " (1M points)") + ": lower left is better", fontsize=10)
        ax.grid(True, which="both", lw=0.3)
    axes[0].legend(fontsize=7)
    # Build time against N for the synthetic sets, with least-squares slopes in log-log.
    ax = axes[-1]
    import math
    for tool, (mark, col, label) in PEER_STYLE.items():
        for kind, ls in (("uniform", "-"), ("clustered", "--")):
            pts = sorted((s["points"], s["tools"][tool]["build_ms"]) for s in sets
                         if s["family"] == f"synthetic {kind}" and tool in s["tools"])
            if len(pts) < 2:
                continue
            lx = [math.log10(n) for n, _ in pts]
            ly = [math.log10(max(ms, 1e-3)) for _, ms in pts]
            mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
            slope = sum((x - mx) * (y - my) for x, y in zip(lx, ly)) / sum((x - mx) ** 2 for x in lx)
            ax.plot([n for n, _ in pts], [ms for _, ms in pts], ls, marker=mark, color=col, ms=4,
                    label=f"{label} {kind} (slope {slope:.2f})" if tool in ("nkd_neural", "nkd_full", "pykdtree", "flann", "nanoflann", "scipy_ckdtree") else None)
    label_axes(ax, "points", "build time [ms]", "build time against point count (synthetic)", fontsize=10)
    ax.legend(fontsize=6)
    save_figure(fig, res, f"peers{suffix}.png", f"nkd against pykdtree, cKDTree, FLANN, nanoflann ({d['machine']})")

PY_STYLE = {"nkd_neural": ("o", "C3", "nkd.KDTree (default)"), "nkd_full": ("s", "C1", "nkd.KDTree full"),
            "pykdtree": ("^", "C0", "pykdtree"), "ckdtree_w1": ("v", "C2", "cKDTree workers=1"),
            "ckdtree_wall": ("D", "C4", "cKDTree workers=-1")}
RAY_STYLE = {"nkd_neural": ("o", "C3", "nkd.RayScene (neural)"), "nkd_full": ("s", "C1", "nkd.RayScene full"),
             "nkd_embree": ("P", "C5", "nkd.RayScene embree"), "embreex": ("^", "C0", "embreex")}


def python_bench(res):
    """From Python: build against 100K 1-NN per point count; ray build against trace throughput."""
    d = load_result(res, "python_bench.json")
    if d is None:
        return
    sizes = sorted({s["points"] for s in d["points"]})
    fig, axes = plt.subplots(1, len(sizes) + 1, figsize=(5.2 * (len(sizes) + 1), 4.8))
    for ax, n in zip(axes, sizes):
        for tool, (mark, col, label) in PY_STYLE.items():
            sets = [s for s in d["points"] if s["points"] == n]
            ax.scatter([s["tools"][tool]["build_ms"] for s in sets], [s["tools"][tool]["knn1_ms"] for s in sets],
                       marker=mark, color=col, label=label, alpha=0.8)
        label_axes(ax, "build [ms]", "100K exact 1-NN queries [ms]",
                   f"{n:,} surface points, one per scene: lower left is better")
    axes[0].legend(fontsize=7)
    ax = axes[-1]
    for tool, (mark, col, label) in RAY_STYLE.items():
        ax.scatter([s["tools"][tool]["build_ms"] for s in d["rays"]],
                   [s["tools"][tool]["rays_per_s"] / 1e6 for s in d["rays"]], marker=mark, color=col, label=label)
    label_axes(ax, "build [ms]", "closest-hit rays [Mrays/s] (random rays into the scene box)",
               "rays, one point per scene: upper left is better", logy=False)
    ax.legend(fontsize=7)
    save_figure(fig, res, "python_bench.png", f"nkd from Python against cKDTree, pykdtree and embreex ({MACHINE})")


def failure_study(res):
    """Final cost over the best builder's, per set and builder (issue 19's study)."""
    d = load_result(res, "failure_study.json")
    if d is None:
        return
    groups = d["nn"] + d["rt"]
    builders = list(groups[0]["builders"])
    fig, ax = plt.subplots(figsize=(13, 5))
    width = 0.8 / len(builders)
    for bi, b in enumerate(builders):
        xs, ys = [], []
        for gi, g in enumerate(groups):
            r = g["builders"].get(b, {})
            if "cost_vs_best" in r:
                xs.append(gi + (bi - len(builders) / 2) * width)
                ys.append(r["cost_vs_best"])
        ax.bar(xs, [y - 1 for y in ys], width, bottom=1, label=b)
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels([g["set"] for g in groups], rotation=30, ha="right", fontsize=8)
    label_axes(ax, "", "final cost / best builder's (log)", "lower is better; 1 = the best builder on that set",
               logx=False)
    ax.legend(fontsize=7, ncol=3)
    save_figure(fig, res, "failure_study.png", f"Where the builders fail ({MACHINE})")


def training_stability(res):
    """The seeds x rates matrix without and with the guards, and the depth-6 drift runs (issue 19)."""
    d = load_result(res, "training_stability.json")
    if d is None:
        return
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for guarded in (False, True):
        for li, lr in enumerate(d["rates"]):
            names = [f"sah_d3_lr{lr:g}_seed{s}" + ("_guarded" if guarded else "") for s in d["seeds"]]
            ys = [d["runs"][n]["kept"] for n in names if n in d["runs"] and "kept" in d["runs"][n]]
            x = li + (0.15 if guarded else -0.15)
            ax[0].scatter([x] * len(ys), ys, color="tab:orange" if guarded else "tab:blue", s=18,
                          label=("guards on" if guarded else "guards off") if li == 0 else None)
    ax[0].set_xticks(range(len(d["rates"])))
    ax[0].set_xticklabels([f"lr {lr:g}" for lr in d["rates"]])
    label_axes(ax[0], "", "test cost / greedy top (kept parameters)",
               "SAH depth 3, 3 seeds per rate, 500 steps (lower is better)", logx=False, logy=False)
    ax[0].legend(fontsize=8)
    ref = d["drift_reference"]["curve"]
    ax[1].plot([s for s, _ in ref], [r for _, r in ref], "k--", lw=1, label="shipped model's phase 1 (earlier build)")
    for name, label in (("sah_d6_seed1_plain", "no guards"), ("sah_d6_seed1_clip", "clip only"),
                        ("sah_d6_seed1_guarded", "clip + cosine + best on validation")):
        r = d["runs"].get(name)
        if r and "curve" in r:
            ax[1].plot([c[0] for c in r["curve"]], [c[1] for c in r["curve"]], marker=".", label=label)
    label_axes(ax[1], "step", "test cost / greedy top", "SAH depth 6 (the run that drifted), seed 1, lr 2e-3",
               logx=False, logy=False)
    ax[1].legend(fontsize=8)
    save_figure(fig, res, "training_stability.png", f"Training stability ({MACHINE})")


def seed_study(res):
    """Per shipped model (or candidate configuration) with a seed study: each seed's test-cost curve (the fine-tune's steps after
    the run's), and each seed's final cost per scene over the full greedy build (issue 20)."""
    for f in sorted(os.listdir(res)):
        if not (f.startswith("seed_study_") and f.endswith(".json")):
            continue
        d = load_result(res, f)
        if "model" not in d or "seeds" not in d:  # a study's raw cost runs (seed_study_*_costs_*.json)
            continue
        name = d["model"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
        runs = os.path.join(res, "training", "seeds")
        for s in d["seeds"]:
            seed = s["seed"]
            steps, ratios = [], []
            shipped = seed == 1 and not RECIPES[name].get("candidate")  # a candidate's seed 1 is a seed run
            if shipped:
                hist = os.path.join(res, "training", f"{name}_validation.json")
                # its record holds the last stage's evaluations: a fine-tune's start after the run's steps
                ph = RECIPES[name]["phases"]
                inits = [k for k, p in enumerate(ph) if p["start"] == "init"]
                offset = ph[inits[-1] - 1]["steps"] if inits else 0
                for v in json.load(open(hist)) if os.path.exists(hist) else []:
                    steps.append(v["step"] + offset)
                    ratios.append(v["ratio"])
            else:
                offset, k = 0, 1
                while os.path.exists(os.path.join(runs, f"{name}_seed{seed}.phase{k}.json")):
                    ph = json.load(open(os.path.join(runs, f"{name}_seed{seed}.phase{k}.json")))
                    if "--init" in ph["command"].split():
                        offset = steps[-1] if steps else 0
                    for v in ph["validation"]:
                        if not steps or v["step"] + offset > steps[-1]:
                            steps.append(v["step"] + offset)
                            ratios.append(v["ratio"])
                    k += 1
            ax[0].plot(steps, ratios, marker=".", label=f"seed {seed}" + (" (shipped)" if shipped else ""))
        ax[0].axhline(1, color="gray", lw=0.5)
        label_axes(ax[0], "step (a fine-tune's after its run's)", "test cost / greedy top",
                   "test cost during training (lower is better)", logx=False, logy=False)
        ax[0].legend(fontsize=8)
        scenes = d["scenes"]
        for i, s in enumerate(d["seeds"]):
            ax[1].scatter([k + 0.12 * (i - 1) for k in range(len(scenes))], [s["final_ratio"][f2] for f2 in scenes],
                          s=22, label=f"seed {s['seed']}: mean {s['mean_final_ratio']:.4f}")
        ax[1].axhline(1, color="gray", lw=0.5)
        ax[1].set_xticks(range(len(scenes)))
        ax[1].set_xticklabels([short(f2) + (" *" if f2 in d["held_out"] else "") for f2 in scenes], rotation=40,
                              ha="right", fontsize=7)
        label_axes(ax[1], "", "final cost / full greedy build",
                   f"model alone, per scene (* held out); mean spread {100 * d['mean_final_spread']:.2f} %",
                   logx=False, logy=False)
        ax[1].legend(fontsize=8)
        save_figure(fig, res, f"seed_study_{name}.png", f"Seeds of {name} ({MACHINE})")


RT_BUILD_STYLE = {"neural": ("o", "C3", "hybrid (neural top, rtcBuildBVH per cell)"),
                  "scene": ("D", "C2", "hybrid (neural top, Embree scene per cell)"),
                  "full": ("s", "C1", "whole scene (rtcBuildBVH into nkd's layout)"),
                  "embree": ("*", "C0", "Embree's own scene")}


def rt_builds(res):
    """Build time against ray time per scene, each over Embree's own scene's, at MEDIUM and HIGH."""
    d = load_result(res, "rt_builds.json")
    if d is None:
        return
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2))
    for ax, q in zip(axes, ("medium", "high")):
        for cfg, (mark, col, label) in RT_BUILD_STYLE.items():
            xs, ys = [], []
            for r in d["rows"]:
                if f"{cfg}_{q}" not in r:
                    continue
                e = r[f"embree_{q}"]
                xs.append(r[f"{cfg}_{q}"]["ms_build"] / e["ms_build"])
                ys.append(r[f"{cfg}_{q}"]["ms_rays"] / e["ms_rays"])
            if xs:
                ax.scatter(xs, ys, marker=mark, color=col, label=label, alpha=0.8, s=60 if cfg == "embree" else 30)
        ax.axvline(1.0, color="k", lw=0.6)
        ax.axhline(1.0, color="k", lw=0.6)
        label_axes(ax, "build time / Embree's own scene's", "ray time / Embree's own scene's",
                   f"{q.upper()}, one point per shared scene: lower left is better", fontsize=10)
        from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(FixedLocator([0.7, 0.8, 0.9, 1.0, 1.2, 1.5, 2.0, 3.0, 4.0]))
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(NullFormatter())
        ax.legend(fontsize=7)
    save_figure(fig, res, "rt_builds.png", f"Ray-tracing builds against rays, 650K path-traced rays ({MACHINE})")


def check_density(res):
    """The nn check's estimate against the final tree it leads to, per pricing (issue 20)."""
    d = load_result(res, "check_density.json")
    if d is None:
        return
    keys = list(d["rows"][0]["ratios"])
    models = list(dict.fromkeys(k.split(": ")[0] for k in keys))
    checks = [k.split(": ")[1] for k in keys if k.startswith(models[0] + ": ") and not k.endswith(": exact")]
    # The old default, the default and the check on n/32 points (the 16K and 32K runs in the table).
    shown = [c for c in ("sample 8K", "expansion 8K", "expansion n/32") if c in checks]
    checks = shown or checks
    fig, axes = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.4), squeeze=False)
    for ax, m in zip(axes[0], models):
        for c, mark in zip(checks, "o^svD"):
            est = [r["ratios"][f"{m}: {c}"]["estimate"] for r in d["rows"]]
            fin = [r["ratios"][f"{m}: {c}"]["final"] for r in d["rows"]]
            ax.scatter(est, fin, marker=mark, s=20, alpha=0.7, label=f"check '{c}'")
        ex = [r["ratios"][f"{m}: exact"]["final"] for r in d["rows"]]
        ax.scatter(ex, ex, marker="x", s=18, c="k", alpha=0.6, label="check on every point (exact)")
        ax.plot([0.5, 1.3], [0.5, 1.3], "k:", lw=0.8)
        ax.axhline(1.0, c="r", lw=0.8)
        label_axes(ax, "the check's estimate (kept / greedy on its points)",
                   "final cost / greedy builder on all points", f"{m} model; above the red line: worse than greedy",
                   logx=False, logy=False, fontsize=8)
        ax.legend(fontsize=7)
    save_figure(fig, res, "check_density.png", f"What the nn check predicts and what it gets ({MACHINE})")


DRAW_LABELS = {"binned": "greedy, binned", "exact": "greedy, exact sweeps", "default": "nkd build's default",
               "checked_all": "neural top checked on every point"}


def draw_study(res):
    """Each builder's final cost over the fast greedy build, per draw of each synthetic set (issue 20)."""
    d = load_result(res, "draw_study.json")
    if d is None:
        return
    sets = list(dict.fromkeys(r["set"] for r in d["rows"]))
    builders = [b for b in d["rows"][0]["builders"] if b != "fast"]
    fig, ax = plt.subplots(figsize=(11, 4.6))
    width = 0.8 / len(builders)
    for bi, (b, mark) in enumerate(zip(builders, "sv^oD")):
        xs, ys = [], []
        for si, name in enumerate(sets):
            for r in d["rows"]:
                if r["set"] == name:
                    xs.append(si + (bi - (len(builders) - 1) / 2) * width)
                    ys.append(r["builders"][b]["cost"] / r["builders"]["fast"]["cost"])
        ax.scatter(xs, ys, marker=mark, s=18, alpha=0.7, label=DRAW_LABELS.get(b, b))
    ax.axhline(1.0, c="r", lw=0.8)
    ax.set_xticks(range(len(sets)))
    ax.set_xticklabels(sets)
    label_axes(ax, "", "final VVH cost / fast greedy build of the same draw",
               f"one marker per draw ({d['points']} points); below the red line: better than the greedy builder",
               logx=False, logy=False)
    ax.legend(fontsize=8, ncol=4)
    save_figure(fig, res, "draw_study.png", f"The draw against the builder ({MACHINE})")


SURFACE_TREES = [("svh", "surface VVH, all points"), ("hyb_svh", "VVH model, checked"),
                 ("hyb2_svh", "surface model, checked"), ("hyb_svh_nocheck", "VVH model, unchecked"),
                 ("hyb2_svh_nocheck", "surface model, unchecked")]


def surface_model(res):
    """A top trained on the surface cost against the VVH-trained one, per scene (issue 20 item 2)."""
    d = load_result(res, "surface_model.json")
    if d is None:
        return
    scenes = [short(p["scene"]) for p in d["scenes"]]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
    panels = (("surface_cost_over_svh", "surface VVH cost / svh's", SURFACE_TREES[1:]),
              ("knn1_over_vvh", "1-NN time / greedy VVH tree's", SURFACE_TREES))
    for ax, (key, ylabel, trees) in zip(axes, panels):
        width = 0.8 / len(trees)
        for ti, (t, label) in enumerate(trees):
            k = [x for x, _ in SURFACE_TREES].index(t)  # one marker and colour per tree in both panels
            xs = [si + (ti - (len(trees) - 1) / 2) * width for si in range(len(scenes))]
            ax.scatter(xs, [p[key][t] for p in d["scenes"]], marker="os^vD"[k], color=f"C{k}", s=22, label=label)
        ax.axhline(1.0, c="gray", lw=0.6)
        if key == "knn1_over_vvh":
            ax.axhline(0.90, c="r", lw=0.8, ls="--")
        ax.set_xticks(range(len(scenes)))
        ax.set_xticklabels(scenes, rotation=60, ha="right", fontsize=7)
        label_axes(ax, "", ylabel, "", logx=False, logy=False)
        ax.legend(fontsize=7)
    save_figure(fig, res, "surface_model.png", f"A top trained on the surface cost, 1M points ({MACHINE})")


def rt_check(res):
    """The rt check: final SAH cost against build time, each over the full greedy build's, per scene
    and check size (issue 20)."""
    d = load_result(res, "rt_check.json")
    if d is None:
        return
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    top = 1.06  # above it (cessna alone): drawn at the edge, its value written beside it
    for k, key in enumerate(d["checks"]):  # "0", then "N" (priced as they stand) and "Nx" (as the full mesh's)
        v = [(r[key]["ms_build"] / r["full"]["ms_build"], r[key]["cost"] / r["full"]["cost"], r["scene"])
             for r in d["scenes"]]
        size = "" if key == "0" else key.rstrip("x")
        hollow = key != "0" and not key.endswith("x")
        colour = "C0" if key == "0" else f"C{['1024', '2048', '8192'].index(size) + 1}"
        ax.scatter([x for x, _, _ in v], [min(y, top) for _, y, _ in v], marker="o" if key == "0" else "s^D"[
            ['1024', '2048', '8192'].index(size)], s=26, facecolors="none" if hollow else colour, edgecolors=colour,
                   label="model alone" if key == "0" else
                   f"checked on {size} triangles, {'as they stand' if hollow else 'expansion-priced'}")
        for x, y, sc in v:
            if y > top:
                ax.annotate(f"{short(sc)} {y:.3f}", (x, top), textcoords="offset points", xytext=(6, -4), fontsize=7)
    ax.set_ylim(0.975, top + 0.004)
    ax.axhline(1.0, c="gray", lw=0.6)
    ax.axvline(1.0, c="gray", lw=0.6)
    ax.axhline(1.02, c="r", lw=0.8, ls="--")
    label_axes(ax, "build time / full greedy build's", "final SAH cost / full greedy build's", "", logx=False,
               logy=False)
    ax.legend(fontsize=8)
    save_figure(fig, res, "rt_check.png", f"The rt check, rt_sah_d4 at depth 4, 10 scenes ({MACHINE})")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="docs/results")
    a = ap.parse_args()
    for f in (core, training, nn_bench, depth_study, rt_bench, rt_builds, capacity, neural, peers, python_bench,
              failure_study, training_stability, seed_study, check_density, draw_study, surface_model, rt_check):
        f(a.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
