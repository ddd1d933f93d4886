#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Tables of the ray-tracing bench (docs/results/bench_rt.json, written by build/bin/nkd_bench_rt)
as docs/results/bench_rt.md: per scene the hybrid/baseline ray-time ratios for both qualities
(paper Fig. 5), SAH costs, builds in parts, the Embree anchor and the correctness check.
    python3 scripts/rt_summary.py [--results docs/results] [--suffix _repeat]
(--suffix: bench_rt{suffix}.json -> bench_rt{suffix}.md, for a repeat run of the same command.)"""
import statistics

import bench_summary


def main():
    a, d = bench_summary.load(__doc__, "bench_rt")
    sc = d["scenes"]
    top = "neural" if "neural_high" in sc[0]["bvhs"] else "greedy"
    c = d["config"]
    out = ["# Ray tracing: hybrid BVHs against Embree", "",
           f"`build/bin/nkd_bench_rt --model {c['model'] or '(none)'}` on this 2-core VM (Embree {d['machine']['embree']}). "
           f"Rays: primary rays of both automatic views ({c['width']}x{c['height']}, {c['paths']} paths per pixel each) and "
           "the diffuse rays of 4 cosine-weighted bounces from them; traced closest-hit on one thread, median of "
           f"{c['repeats']} runs. Baseline: Embree's rtcBuildBVH over the whole scene, in our 4-wide layout; hybrid: "
           f"the {top} top tree (depth {c['depth']}, 2048 triangle samples), exact clipping, every leaf built by rtcBuildBVH "
           "at the same quality. Same traversal for both. Ratios < 1: the hybrid is faster.", "",
           "## Ray time and SAH cost, hybrid / baseline", "",
           f"| scene | triangles | high: primary | high: diffuse | high: SAH | medium: primary | medium: diffuse | medium: SAH | greedy top, high: primary / diffuse |",
           "|---|---|---|---|---|---|---|---|---|"]
    wins = {k: 0 for k in ("high_primary", "high_diffuse", "medium_primary", "medium_diffuse")}
    for s in sc:
        r = s["hybrid_over_baseline"]
        h, m, g = r[f"{top}_high"], r[f"{top}_medium"], r["greedy_high"]
        for q, v in (("high", h), ("medium", m)):
            for kind in ("primary", "diffuse"):
                wins[f"{q}_{kind}"] += v[kind] <= 1.0
        out.append(f"| {s['scene']} | {s['triangles']:,} | {h['primary']:.3f} | {h['diffuse']:.3f} | {h['sah_cost']:.3f} "
                   f"| {m['primary']:.3f} | {m['diffuse']:.3f} | {m['sah_cost']:.3f} | {g['primary']:.3f} / {g['diffuse']:.3f} |")
    med = lambda q, k: statistics.median(s["hybrid_over_baseline"][f"{top}_{q}"][k] for s in sc)
    out += ["", f"Medians: high {med('high', 'primary'):.3f} / {med('high', 'diffuse'):.3f}, medium "
            f"{med('medium', 'primary'):.3f} / {med('medium', 'diffuse'):.3f} (primary / diffuse). Hybrid at or below "
            f"the baseline: high primary {wins['high_primary']}/{len(sc)}, high diffuse {wins['high_diffuse']}/{len(sc)}, "
            f"medium primary {wins['medium_primary']}/{len(sc)}, medium diffuse {wins['medium_diffuse']}/{len(sc)} scenes.",
            ""]
    if "nodes_primary" in sc[0]["hybrid_over_baseline"][f"{top}_high"]:
        out += ["## Work per ray behind the times, hybrid / baseline (deterministic)", "",
                "Inner nodes entered (each a 4-wide box test) and triangles tested (in 4-wide groups) per ray, "
                "hybrid over baseline; beside them the time ratios of the first table.", "",
                "| scene | high primary: nodes / triangles / time | high diffuse: nodes / triangles / time | medium primary: nodes / triangles / time | medium diffuse: nodes / triangles / time | baseline high, per primary ray: nodes, triangles |",
                "|---|---|---|---|---|---|"]
        for s in sc:
            r = s["hybrid_over_baseline"]
            cells = []
            for q in ("high", "medium"):
                for kind in ("primary", "diffuse"):
                    v = r[f"{top}_{q}"]
                    cells.append(f"{v['nodes_' + kind]:.3f} / {v['triangles_' + kind]:.3f} / {v[kind]:.3f}")
            w = s["bvhs"]["full_high"]["work_per_ray"]["primary"]
            out.append(f"| {s['scene']} | " + " | ".join(cells) + f" | {w['nodes']:.1f}, {w['triangles']:.1f} |")
        out.append("")
    out += ["## Builds (ms, all threads) and references", "",
            "| scene | baseline high | hybrid high = top + clip/distribute + leaf builds + assemble | duplication | baseline medium | hybrid medium | spatial-split refs (baseline high) |",
            "|---|---|---|---|---|---|---|"]
    for s in sc:
        b = s["bvhs"]
        hh = b[f"{top}_high"]
        ms = hh["ms"]
        out.append(f"| {s['scene']} | {b['full_high']['ms_build']:.0f} | {hh['ms_build']:.0f} = {ms['top']:.1f} + "
                   f"{ms['distribute_clip']:.0f} + {ms['leaf_builds']:.0f} + {ms['assemble']:.0f} | "
                   f"{100 * hh['duplication']:.2f} % | {b['full_medium']['ms_build']:.0f} | {b[f'{top}_medium']['ms_build']:.0f} | "
                   f"{b['full_high']['spatial_split_refs']:,} |")
    out += ["", "## Throughput against Embree and correctness", "",
            "| scene | rays | ours (baseline high) M rays/s | Embree rtcIntersect1 M rays/s | ours / Embree time | hit/miss differ | distance differ (strict) | other triangle (ties) | hybrid = baseline | renders identical |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for s in sc:
        n = s["rays"]["primary"] + s["rays"]["diffuse"]
        b = s["bvhs"]["full_high"]
        e = s["embree_rtcIntersect1"]
        ours = n / (b["primary_ms"] + b["diffuse_ms"]) / 1e3
        emb = n / (e["primary_ms"] + e["diffuse_ms"]) / 1e3
        k = s["check"]
        out.append(f"| {s['scene']} | {k['rays']:,} | {ours:.2f} | {emb:.2f} | {s['ours_over_embree_time']:.2f} | "
                   f"{k['hit_miss_vs_embree']} | {k['far_vs_embree']} ({k.get('far_strict_vs_embree', k['far_vs_embree'])}) | "
                   f"{k['other_triangle_vs_embree']} ({k['ties_vs_embree']}) | "
                   f"{'yes' if k['hybrid_vs_baseline_differ'] == 0 else 'no: ' + str(k['hybrid_vs_baseline_differ'])} | "
                   f"{'yes' if all(v['identical'] for v in s['render_identical']) else 'no'} |")
    out += ["", "Distance differ: beyond 1e-4 relative and beyond the float resolution of the ray origin (strict: 1e-4 "
            "relative alone; those are rays of a few 1e-5 scene units off a surface). Ties: both hits at the same point "
            "within 1e-6 relative (rays through shared edges and vertices, coplanar duplicates)."]
    bench_summary.write(a, "bench_rt", out)


if __name__ == "__main__":
    main()
