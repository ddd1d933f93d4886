#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Tables of the nearest-neighbour bench (docs/results/bench_nn.json, written by
build/bin/nkd_bench_nn) as docs/results/bench_nn.md: per scene the hybrid/greedy query-time ratios
(paper Fig. 4) with the trees' VVH costs, exact 1-NN throughput against FLANN and nanoflann, the
radius sensitivity (paper §6.3), FLANN's randomized trees, and the builds in parts.
    python3 scripts/nn_summary.py [--results docs/results] [--suffix _repeat]
(--suffix: bench_nn{suffix}.json -> bench_nn{suffix}.md, for a repeat run of the same command.)"""
import json
import os
import statistics

import bench_summary


def main():
    a, d = bench_summary.load(__doc__, "bench_nn")
    sc = d["scenes"]
    c = d["config"]
    n = len(sc)
    out = ["# Nearest neighbours: hybrid k-d trees against the greedy tree, FLANN and nanoflann", "",
           f"`build/bin/nkd_bench_nn` on this 2-core VM, hybrid top: {d['hybrid_top']}, checked on {c['check']:,} "
           "points as `nkd build` does (0: no check; " + ("pruned: a split of the top kept only where it costs less, "
           "populated and expanded, than the greedy builder's subtree from its node)." if "pruned" in sc[0]["hybrid"]["check"]
           else "this run's check was the former one: the model's top against the greedy top on the same samples, the "
           "cheaper kept).") + f" Per scene {c['points']:,} area-weighted "
           f"surface samples and {c['batches']} batches of {c['queries']:,} surface queries; one thread; every time a "
           "median over the batches, every ratio the median of the per-batch ratios (the trees, and for 1-NN FLANN "
           "and nanoflann, timed back to back on each batch after an untimed warm-up run, the start rotating). "
           "Ratios < 1: the hybrid is faster.", "",
           "## Query time and VVH cost, hybrid / greedy tree (same traversal, same layout)", "",
           "Each query kind timed with the queries in spatial order (the batch API's default: Morton order, sorted "
           "inside the call) and as generated (input order, the paper's setting). The spatial order's coherence "
           "depends on where the split planes sit on its grid as well as on the tree's cost.", "",
           "| scene | triangles | VVH cost | top | point location: spatial / input | 1-NN: spatial / input | radius r = 1e-4: spatial / input |",
           "|---|---|---|---|---|---|---|"]
    kinds = ("locate", "knn1", "radius")
    wins = {(k, o): 0 for k in kinds for o in ("", "_input_order")}
    wins_cost = 0
    has_input = "ratio_hybrid_over_greedy_input_order" in sc[0]
    for s in sc:
        r = s["ratio_hybrid_over_greedy"]
        ri = s.get("ratio_hybrid_over_greedy_input_order", {})
        cost = s["hybrid"]["cost"] / s["greedy"]["cost"]
        wins_cost += cost < 1
        for k in kinds:
            wins[(k, "")] += r[k] < 1
            wins[(k, "_input_order")] += ri.get(k, 1) < 1
        chk = s["hybrid"]["check"]
        if not chk["points"]:
            kept = "-"
        elif "pruned" in chk:  # the check prunes the top (check.h)
            kept = "root: greedy tree" if chk["replaced"] else f"model, {chk['pruned']} pruned"
        else:  # results of the former check against the greedy top
            kept = "greedy" if chk["replaced"] else "model"
        cell = lambda k: f"{r[k]:.3f} / {ri[k]:.3f}" if k in ri else f"{r[k]:.3f}"
        out.append(f"| {s['scene']} | {s['triangles']:,} | {cost:.3f} | {kept} | {cell('locate')} | {cell('knn1')} | "
                   f"{cell('radius')} |")
    med = lambda k, o="": statistics.median(s["ratio_hybrid_over_greedy" + o][k] for s in sc)
    med_cost = statistics.median(s["hybrid"]["cost"] / s["greedy"]["cost"] for s in sc)
    line = (f"Medians: cost {med_cost:.3f}; spatial order: point location {med('locate'):.3f}, 1-NN {med('knn1'):.3f}, "
            f"radius {med('radius'):.3f}")
    if has_input:
        io = "_input_order"
        line += (f"; input order: point location {med('locate', io):.3f}, 1-NN {med('knn1', io):.3f}, radius "
                 f"{med('radius', io):.3f}")
    line += (f". Hybrid below the greedy tree: cost {wins_cost}/{n}; spatial order: point location "
             f"{wins[('locate', '')]}/{n}, 1-NN {wins[('knn1', '')]}/{n}, radius {wins[('radius', '')]}/{n}")
    if has_input:
        line += (f"; input order: point location {wins[('locate', io)]}/{n}, 1-NN {wins[('knn1', io)]}/{n}, radius "
                 f"{wins[('radius', io)]}/{n}")
    out += ["", line + " scenes.",
            "", "## Exact 1-NN throughput (M queries/s, one thread) and exactness", "",
            "Our batch search sorts the queries into Morton order inside the timed call; FLANN 1.9.2 (exact single "
            "kd-tree, unlimited checks) and nanoflann are timed on the queries as given and on the queries already "
            "in our order (their sort not timed); 'hybrid, unsorted' is our search with `QueryOrder::kInput`, "
            "on the queries as given like FLANN's and nanoflann's first columns.", "",
            "| scene | hybrid | hybrid, unsorted | greedy | FLANN | nanoflann | FLANN, our order | nanoflann, our order | hybrid / FLANN time | hybrid unsorted / FLANN time | hybrid / FLANN time, our order | hybrid / nanoflann time, our order | answers checked | differ from FLANN |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in sc:
        t = s["throughput_1nn_qps"]
        unsorted = t.get("hybrid_input_order", float("nan"))
        r_unsorted = s.get("ratio_1nn_time_over_flann_input_order", {}).get("hybrid", float("nan"))
        out.append(f"| {s['scene']} | {t['hybrid'] / 1e6:.2f} | {unsorted / 1e6:.2f} | {t['greedy'] / 1e6:.2f} | "
                   f"{t['flann_exact'] / 1e6:.2f} | {t['nanoflann'] / 1e6:.2f} | {t['flann_exact_same_order'] / 1e6:.2f} | "
                   f"{t['nanoflann_same_order'] / 1e6:.2f} | {s['ratio_1nn_time_over_flann']['hybrid']:.2f} | "
                   f"{r_unsorted:.2f} | {s['ratio_1nn_time_over_flann_same_order']['hybrid']:.2f} | "
                   f"{s['ratio_1nn_time_over_nanoflann_same_order']['hybrid']:.2f} | "
                   f"{s['ours_vs_flann_1nn_checked']:,} | {s['ours_vs_flann_1nn_mismatches']} |")
    faster = lambda key: sum(s.get(key, {}).get("hybrid", 2) < 1 for s in sc)
    out += ["", f"Hybrid faster than FLANN on the queries as given on {faster('ratio_1nn_time_over_flann')}/{n} scenes, "
            f"than nanoflann on {faster('ratio_1nn_time_over_nanoflann')}/{n}; neither sorting: FLANN "
            f"{faster('ratio_1nn_time_over_flann_input_order')}/{n}, nanoflann "
            f"{faster('ratio_1nn_time_over_nanoflann_input_order')}/{n}; given our order: FLANN "
            f"{faster('ratio_1nn_time_over_flann_same_order')}/{n}, nanoflann "
            f"{faster('ratio_1nn_time_over_nanoflann_same_order')}/{n}. Differ: 1-NN distance beyond 1e-6 relative of "
            "FLANN's (an equal distance at another index is a tie, not a difference).",
            "", "## Radius sensitivity (paper §6.3), hybrid / greedy time", "",
            "10K queries of the first batch, 5 interleaved rounds. As in the paper, the greedy tree and the "
            "hybrid's expansion are built for the radius at hand (the model was trained at r = 1e-4; the hybrid's "
            "top is the model's, unchecked); beside it the trees built for 1e-4. Last column: the greedy tree built "
            "for the radius against the one built for 1e-4, query time (what building for the radius buys).", "",
            "| scene | r (% diag) | mean count | hybrid / greedy, trees for r | VVH cost, trees for r | hybrid / greedy, trees for 1e-4 | greedy for r / greedy for 1e-4 | counts equal |",
            "|---|---|---|---|---|---|---|---|"]
    sens_ratios, sens_fixed, own = [], [], []
    for s in sc:
        for x in s.get("radius_sensitivity", []):
            if "trees_at_1e-4" not in x:  # older runs timed the 1e-4 trees only
                continue
            f = x["trees_at_1e-4"]
            sens_ratios.append(x["ratio"])
            sens_fixed.append(f["ratio"])
            own.append(x["greedy_ms"] / f["greedy_ms"])
            out.append(f"| {s['scene']} | {x['radius_pct_diag']:g} | {x['mean_count']:.0f} | {x['ratio']:.3f} | "
                       f"{x['hybrid_cost'] / x['greedy_cost']:.3f} | {f['ratio']:.3f} | {own[-1]:.3f} | "
                       f"{'yes' if x['counts_equal'] else 'NO'} |")
    if sens_ratios:
        within = sum(abs(v - 1) <= 0.01 for v in sens_ratios)
        out += ["", f"Trees for r: hybrid / greedy {min(sens_ratios):.3f}-{max(sens_ratios):.3f} (median "
                f"{statistics.median(sens_ratios):.3f}), within 1 % of 1 on {within}/{len(sens_ratios)} (the paper: "
                f"within 1 %); below 1 on {sum(v < 1 for v in sens_ratios)}/{len(sens_ratios)}. Trees for 1e-4: "
                f"{min(sens_fixed):.3f}-{max(sens_fixed):.3f}. Radius queries on the greedy tree built for the radius take "
                f"{min(own):.3f}-{max(own):.3f}x the time they take on the greedy tree built for 1e-4."]
    paths = os.path.join(a.results, "bench_paths.json")
    if os.path.exists(paths):
        pj = {x["scene"]: x for x in json.load(open(paths))["scenes"]}
        out += ["", "## Query paths (`build/bin/nkd_bench_paths`, batch 0's queries; not a timing)", "",
                "Mean depth of the leaf a surface query descends to, and, with the queries in spatial order, the nodes "
                "of its path it shares with the query before it and the new ones (what the cache and the branch "
                "predictor have not just seen), beside the point-location ratios above.", "",
                "| scene | leaf depth: hybrid / greedy | shared path: hybrid / greedy | new nodes per query: hybrid / greedy | new nodes ratio | point location: spatial / input |",
                "|---|---|---|---|---|---|"]
        for s in sc:
            x = pj.get(s["scene"])
            if not x:
                continue
            h, g = x["hybrid"], x["greedy"]
            r, ri = s["ratio_hybrid_over_greedy"], s.get("ratio_hybrid_over_greedy_input_order", {})
            out.append(f"| {s['scene']} | {h['mean_leaf_depth']:.2f} / {g['mean_leaf_depth']:.2f} | "
                       f"{h['spatial_order_shared_path']:.2f} / {g['spatial_order_shared_path']:.2f} | "
                       f"{h['spatial_order_new_nodes']:.2f} / {g['spatial_order_new_nodes']:.2f} | "
                       f"{h['spatial_order_new_nodes'] / g['spatial_order_new_nodes']:.3f} | "
                       f"{r['locate']:.3f} / {ri.get('locate', float('nan')):.3f} |")
        if all("work" in x["hybrid"] for x in pj.values()):
            out += ["", "Search work on each tree's own leaves (the same bench, counted, checked against nkd's search): "
                    "per query, nodes visited and points measured by an exact 1-NN search and by a radius search at "
                    "the VVH's r (every node whose box is within r of the query: what the VVH cost counts, but for "
                    "queries on the surfaces instead of uniform in the volume), hybrid / greedy, beside the VVH cost "
                    "and the time ratios above (input order).", "",
                    "The two 'VVH work' columns are the VVH's own model of a search (`vvh_query_work`: ct per inner node "
                    "and ci per point of each leaf whose box expanded by r holds the query) averaged over 100K queries "
                    "uniform in the root box expanded by r (its mean is the VVH cost: the column checks that) and over "
                    "the surface queries: what the cost the trees minimise predicts for the queries that are timed.", "",
                    "| scene | VVH cost | VVH work, uniform queries | VVH work, surface queries | 1-NN nodes | 1-NN points | "
                    "1-NN time | radius nodes | radius points | radius time |",
                    "|---|---|---|---|---|---|---|---|---|---|"]
            wr = {k: [] for k in ("vvh_uniform", "vvh_surface", "knn1_nodes", "knn1_points", "radius_nodes",
                                  "radius_points")}
            for s in sc:
                x = pj.get(s["scene"])
                if not x:
                    continue
                h, g = x["hybrid"]["work"], x["greedy"]["work"]
                ri = s.get("ratio_hybrid_over_greedy_input_order", {})
                for k in wr:
                    wr[k].append(h[k] / g[k])
                out.append(f"| {s['scene']} | {s['hybrid']['cost'] / s['greedy']['cost']:.3f} | "
                           f"{wr['vvh_uniform'][-1]:.3f} | {wr['vvh_surface'][-1]:.3f} | {wr['knn1_nodes'][-1]:.3f} | {wr['knn1_points'][-1]:.3f} | {ri.get('knn1', float('nan')):.3f} | "
                           f"{wr['radius_nodes'][-1]:.3f} | {wr['radius_points'][-1]:.3f} | "
                           f"{ri.get('radius', float('nan')):.3f} |")
            out += ["", "Medians, hybrid / greedy: " + ", ".join(
                f"{k.replace('_', ' ')} {statistics.median(v):.3f} (below 1 on {sum(y < 1 for y in v)}/{len(v)})"
                for k, v in wr.items()) + "."]
    out += ["", "## FLANN randomized kd-trees (4 trees): recall@1 against queries/s", "",
            "| scene | " + " | ".join(f"checks {x['checks']}" for x in sc[0]["flann_randomized_4trees"][1:]) +
            " | hybrid, exact |", "|---|" + "---|" * len(sc[0]["flann_randomized_4trees"])]
    for s in sc:
        cells = [f"{x['recall']:.3f} @ {x['qps'] / 1e3:.0f}K" for x in s["flann_randomized_4trees"][1:]]
        out.append(f"| {s['scene']} | " + " | ".join(cells) + f" | 1.000 @ {s['throughput_1nn_qps']['hybrid'] / 1e3:.0f}K |")
    out += ["", "## Builds (ms, all threads)", "",
            "| scene | greedy on all points | hybrid = inference + check + populate + expand | hybrid / greedy |",
            "|---|---|---|---|"]
    for s in sc:
        b = s["hybrid"]["build_ms"]
        tot = b["top"] + b["check"] + b["populate"] + b["expand"]
        out.append(f"| {s['scene']} | {s['greedy']['build_ms']:.0f} | {tot:.0f} = {b['top']:.1f} + {b['check']:.0f} + "
                   f"{b['populate']:.0f} + {b['expand']:.0f} | {tot / s['greedy']['build_ms']:.3f} |")
    out += ["", "Top: the neural top tree (its inference) or the greedy top on 2048 samples."]
    bench_summary.write(a, "bench_nn", out)


if __name__ == "__main__":
    main()
