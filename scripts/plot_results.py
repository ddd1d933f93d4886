#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Draws every chart from the committed result files in docs/results (one command):
  python3 scripts/plot_results.py [--results docs/results]
Needs matplotlib (pip install matplotlib). Charts whose result file is missing are skipped."""
import argparse, csv, json, os, sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

MACHINE = "2-core Xeon VM, PoCL 3.1 CPU device"


def short(s):
    return s.replace(".glb", "").replace("_terrain", "").replace("iceland_", "ice_")


def core(res):
    p = os.path.join(res, "core_builders.json")
    if not os.path.exists(p):
        return
    rows = json.load(open(p))["rows"]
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
        ax.set_xscale("log")
        ax.set_xlabel("build time [ms] (top + populate + expand)")
        ax.set_ylabel("final cost / greedy-on-all cost")
        ax.set_title(f"{task}: {'VVH' if task == 'nn' else 'SAH'} cost against build time")
        ax.axhline(1, color="gray", lw=0.5)
        ax.legend(fontsize=8)
    fig.suptitle(f"Core builders on the 10 shared scenes ({MACHINE})")
    fig.tight_layout()
    fig.savefig(os.path.join(res, "core_cost_vs_build.png"), dpi=110)
    plt.close(fig)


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
        hist = os.path.join(d, f.replace(".csv", "_validation.json"))
        meta = os.path.join("models", f.replace(".csv", ".nkdm.json"))
        v = json.load(open(hist)) if os.path.exists(hist) else json.load(open(meta))["validation"] if os.path.exists(meta) else None
        if v:
            ax[1].plot([x["step"] for x in v], [x["ratio"] for x in v], marker="o")
            ax[1].axhline(1, color="gray", lw=0.5)
            ax[1].set_xlabel("step")
            ax[1].set_ylabel("test cost: neural / greedy top tree")
        fig.suptitle(f"Training {f.replace('.csv', '')} ({MACHINE})")
        fig.tight_layout()
        fig.savefig(os.path.join(res, f"training_{f.replace('.csv', '')}.png"), dpi=110)
        plt.close(fig)


def nn_bench(res):
    p = os.path.join(res, "bench_nn.json")
    if not os.path.exists(p):
        return
    sc = json.load(open(p))["scenes"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    for s in sc:
        h, g = s["hybrid"], s["greedy"]
        hb = h["build_ms"]["top"] + h["build_ms"]["populate"] + h["build_ms"]["expand"]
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
    fig.suptitle(f"Nearest neighbours, 1M surface samples per scene ({MACHINE})")
    fig.tight_layout()
    fig.savefig(os.path.join(res, "nn_queries.png"), dpi=110)
    plt.close(fig)


def depth_study(res):
    p = os.path.join(res, "depth_study.json")
    if not os.path.exists(p):
        return
    d = json.load(open(p))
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
    fig.suptitle(f"Fig. 3 on the shared scenes: greedy top trees from samples ({MACHINE})")
    fig.tight_layout()
    fig.savefig(os.path.join(res, "depth_study.png"), dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default="docs/results")
    a = ap.parse_args()
    for f in (core, training, nn_bench, depth_study):
        f(a.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
