#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Models trained on the expansion leaf term against the same models on Eq. 4's ci N (issue 20
items 1, 3, 4): per model and scene, the final cost of the model's own top (recursive inference,
--check 0) and of nkd's default checked build, both over the greedy builder on all points
(--builder full), 1M points, fast expansion. Groups of seeds give the seed spread of the mean final
cost (max - min over the seeds' means, relative to their mean).

  build/venv/bin/python3 scripts/leaf_term_models.py            # builds what is missing, then reports
  build/venv/bin/python3 scripts/leaf_term_models.py --report   # from docs/results/leaf_term_models.json
Models: models/ablation/leaf_term/*.nkdm (d3: small encoder, depth 3, 3 training scenes, 2,000
steps, seeds 1-3, configs trainer/configs/ablation/leaf_term_{lin,exp}_d3.json), the shipped d5
model, the d5 small-encoder ablation on ci N (seeds 1 and 2, trainer/configs/ablation/nn_vvh_d5_small.json,
2,712 steps each; seed 2 with --data-seed 1, the data of seed 1), and the d5 models on the expansion term
(trainer/configs/ablation/nn_vvh_d5_expansion*.json; their commands in the models' sidecars).
"""
import json
import os
import statistics

from common import ROOT, md_table, nkd_build, scene_files, study_parser

GROUPS = {
    "d3, ci N": ["models/ablation/leaf_term/lin_d3_s%d.nkdm" % s for s in (1, 2, 3)],
    "d3, expansion": ["models/ablation/leaf_term/exp_d3_s%d.nkdm" % s for s in (1, 2, 3)],
    "d5, ci N (shipped, compact encoder)": ["models/nn_vvh_d5.nkdm"],
    "d5, ci N (small encoder), seeds 1-2": ["models/ablation/nn_vvh_d5_small.nkdm",
                                             "models/ablation/nn_vvh_d5_small_s2.nkdm"],
    "d5, expansion (small encoder, 1,800 steps)": ["models/ablation/nn_vvh_d5_expansion.nkdm"],
    "d5, expansion, softmin t 0.1 (700 steps)": ["models/ablation/nn_vvh_d5_expansion_t01.nkdm"],
    "d5, shipped model fine-tuned on expansion (600 steps)": ["models/ablation/nn_vvh_d5_expansion_finetune.nkdm"],
}
OUT = "leaf_term_models.json"


def measure(args, old):
    runs = old.get("runs", {})
    for f in scene_files(args.scenes):
        path = os.path.join(args.scenes, f)
        key = f + "|full"
        if key not in runs:
            runs[key] = nkd_build(args.nkd, [path, "--task", "nn", "--builder", "full"])["final"]["cost_abs"]
        for models in GROUPS.values():
            for m in models:
                if not os.path.exists(os.path.join(ROOT, m)):
                    continue
                for check in ("0", "default"):
                    key = "%s|%s|%s" % (f, m, check)
                    if key in runs:
                        continue
                    extra = ["--check", "0"] if check == "0" else []
                    runs[key] = nkd_build(args.nkd, [path, "--task", "nn", "--builder", "neural", "--model", m] +
                                          extra)["final"]["cost_abs"]
                    print(key, "%.4f" % (runs[key] / runs[f + "|full"]), flush=True)
    return {"runs": runs}


def chart(runs, scenes, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(15, 5), sharey=True)
    for ax, check, title in ((axes[0], "0", "model alone (--check 0)"), (axes[1], "default", "checked (nkd's default)")):
        for gi, (name, models) in enumerate(GROUPS.items()):
            models = [m for m in models if "%s|%s|%s" % (scenes[0], m, check) in runs]
            if not models:
                continue
            x0 = [i + 0.11 * (gi - (len(GROUPS) - 1) / 2) for i in range(len(scenes))]
            per = [[runs["%s|%s|%s" % (f, m, check)] / runs[f + "|full"] for f in scenes] for m in models]
            mean = [statistics.mean(c) for c in zip(*per)]
            line = ax.plot(x0, mean, "o", label="%s (mean %.3f)" % (name, statistics.mean(mean)))[0]
            for p in per if len(per) > 1 else []:
                ax.plot(x0, p, ".", color=line.get_color(), alpha=0.4, ms=4)
        ax.axhline(1, color="gray", lw=0.6)
        ax.set_xticks(range(len(scenes)))
        ax.set_xticklabels([f.removesuffix(".glb")[:12] for f in scenes], rotation=40, ha="right", fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("final VVH cost / greedy builder on all points")
    fig.suptitle("Leaf term: ci N (Eq. 4) against the expansion term; small dots: seeds (1M points, 2-core VM)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def report(data, args):
    runs = data["runs"]
    scenes = scene_files(args.scenes)
    rows, summary = [], {}
    for name, models in GROUPS.items():
        models = [m for m in models if "%s|%s|0" % (scenes[0], m) in runs]
        if not models:
            continue
        for check in ("0", "default"):
            per_seed = [[runs["%s|%s|%s" % (f, m, check)] / runs[f + "|full"] for f in scenes] for m in models]
            means = [statistics.mean(s) for s in per_seed]
            per_scene = [statistics.mean(col) for col in zip(*per_seed)]
            spread = (max(means) - min(means)) / statistics.mean(means) if len(means) > 1 else 0.0
            summary["%s, check %s" % (name, check)] = {"mean": statistics.mean(means), "worst": max(max(s) for s in per_seed),
                                                      "seed_means": means, "seed_spread": spread}
            rows.append([name, "model alone" if check == "0" else "checked (default)", len(models)] +
                        ["%.3f" % v for v in per_scene] +
                        ["**%.3f**" % statistics.mean(means), "%.3f" % max(max(s) for s in per_seed),
                         "%.2f %%" % (100 * spread) if len(means) > 1 else "-"])
    short = [f.removesuffix(".glb")[:10] for f in scenes]
    lines = ["# Models on the expansion leaf term", "", "`build/venv/bin/python3 scripts/leaf_term_models.py` (this 2-core "
             "VM). " + __doc__.split("\n\n")[0].replace("\n", " "), "",
             "Final cost / the greedy builder on all points (seeds averaged per scene; mean over scenes; worst over "
             "seeds and scenes; seed spread of the mean):", ""]
    lines += md_table(["model", "build", "seeds"] + short + ["mean", "worst", "seed spread"], rows)
    lines += ["", "What the runs say (training curves: docs/results/training/, `training_ablation_nn_vvh_d5_expansion*.png`):",
              "",
              "- Depth 3: on the expansion term the model learns tops the term prices at 0.91-0.92x the greedy top's "
              "(ci N: 1.03-1.05x on its own objective), and the final trees gain about 1 % on average (model alone), "
              "with the seeds 2-3 % apart: above the issue's 1 % bound for both terms.",
              "- Depth 5 from scratch on the term (1,800 steps, 19 min; 700 steps with softmin t 0.1): the model never "
              "beats the greedy top on the term's own objective (best 1.02x and 1.00x), and its final trees are "
              "worse than the shipped model's. The shipped model, trained on ci N, already scores 0.97x the greedy "
              "top on the term; fine-tuning it on the term drifts upwards (the validation choice keeps an early "
              "step). At depth 5 a top leaf holds about 64 samples, and the term's gradient through the tight boxes "
              "rests on the few samples on their faces.",
              "- So no model on the term is shipped: the term is a better objective where it is optimised exactly "
              "(leaf_term.md: the oracle), but the trainer does not yet get there at depth 5.",
              "- The small encoder on ci N (561 parameters per level against the shipped compact encoder's 2,145), "
              "two seeds (issue 20 item 4): checked, both seeds beat the shipped model (0.947 and 0.968 against "
              "0.973); alone they straddle it (1.010 and 1.021 against 1.013). Their spread, 1.0 % alone and 2.2 % "
              "checked, is above the issue's 1 % bound, and cessna_c172p alone makes it: checked, seed 1 reaches "
              "0.668 there and seed 2 0.886 (a sparse scene, where one top split that carves a large empty region "
              "decides the cost); without cessna the checked means are 0.978 and 0.977 (0.06 % apart), and the "
              "trainer's held-out test costs 0.927 and 0.923. By the issue's rule the configuration is not shipped; "
              "a third seed was not trained for lack of time."]
    chart(runs, scenes, os.path.join(ROOT, args.out, "leaf_term_models.png"))
    lines += ["", "![final costs](leaf_term_models.png)"]
    with open(os.path.join(ROOT, args.out, "leaf_term_models.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    data["summary"] = summary
    with open(os.path.join(ROOT, args.out, OUT), "w") as f:
        json.dump(data, f, indent=1)
    for k, v in summary.items():
        print("%-40s mean %.4f worst %.4f spread %.2f %%" % (k, v["mean"], v["worst"], 100 * v["seed_spread"]))


def main():
    ap = study_parser(__doc__)
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args()
    path = os.path.join(ROOT, args.out, OUT)
    old = json.load(open(path)) if os.path.exists(path) else {}
    data = old if args.report else measure(args, old)
    report(data, args)


if __name__ == "__main__":
    main()
