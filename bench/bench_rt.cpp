// SPDX-License-Identifier: MIT
// Ray-tracing bench (issue 6, paper §6.4 / Fig. 5 scaled to this machine). Per scene:
//  - BVHs in one layout: Embree's rtcBuildBVH over the whole scene (the baseline) and the hybrids
//    (a top k-d tree of depth D on M = 2048 triangle samples, neural from --model or greedy,
//    converted with exact clipping, each leaf expanded by rtcBuildBVH), at HIGH (spatial splits)
//    and MEDIUM (binned SAH) quality; build time in parts, SAH cost, references, duplication.
//  - rays: primary rays of both automatic views (W x H x P each) and the diffuse rays of 4
//    cosine-weighted bounces from them (the path tracer's waves), traced closest-hit on one thread
//    through every BVH with the same traversal; R repeats, each through every BVH in turn (the
//    start rotating); medians of the times and of the per-repeat hybrid/baseline ratios; the work
//    per ray behind them (nodes entered, leaves, triangles tested; deterministic). Embree's own
//    scene and rtcIntersect1 over the same rays: the anchor.
//  - correctness: every ray's hybrid (HIGH) hit against rtcIntersect1 (hit/miss, distance 1e-4
//    relative, same triangle but for ties), hybrid hits equal to the baseline's bit for bit, and
//    the hybrid and baseline render the same image.
//
//   nkd_bench_rt [--scenes DIR] [--scene FILE] [--model rt.nkdm] [--depth D] [--width W]
//                [--height H] [--paths P] [--repeats R] [--renders DIR] [--max-leaf K] [--sah-block B]
//                [--json out.json] [--csv out.csv]
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <utility>

#include "bench_common.h"
#include "nkd/app/args.h"
#include "nkd/bvh/embree_scene.h"
#include "nkd/bvh/pipeline.h"
#include "nkd/cl/context.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/io/gltf.h"
#include "nkd/io/scenes.h"
#include "nkd/neural/model.h"
#include "nkd/render/path_tracer.h"

using namespace nkd;
using json = nlohmann::json;

namespace {

struct Variant {
  std::string name;  // full_high, neural_high, greedy_high, ...
  RtBuildReport rep;
  std::unique_ptr<BvhTracer> tracer;
};

json build_json(const RtBuildReport& r) {
  json j = {{"sah_cost", r.cost.normalised},
            {"nodes", r.bvh.nodes.size()},
            {"references", r.bvh.prim_indices.size()},
            {"depth", r.bvh.depth()},
            {"ms_build", r.ms_build()}};
  if (r.request.builder == Builder::kFull) {
    j["spatial_split_refs"] = r.full.leaf_refs - r.full.input_refs;
  } else {
    j["top_depth"] = r.top_depth;
    j["top_leaves"] = r.top_leaves;
    j["empty_top_leaves"] = r.hybrid.empty_leaves;
    j["duplication"] = r.hybrid.duplication();
    j["ms"] = {{"top", r.ms_top},
               {"distribute_clip", r.hybrid.ms_distribute},
               {"leaf_builds", r.hybrid.ms_leaves},
               {"assemble", r.hybrid.ms_assemble}};
  }
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    cli::Args args(argc, argv, 1, {"help"},
                   {"scenes", "scene", "model", "depth", "width", "height", "paths", "repeats", "renders", "json",
                    "csv", "max-leaf", "sah-block", "only-high", "inference"});
    if (args.flag("help")) {
      std::puts(
          "nkd_bench_rt [--scenes DIR] [--scene FILE] [--model rt.nkdm] [--inference recursive|greedy] [--depth D]\n"
          "             [--width W] [--height H]\n"
          "             [--paths P] [--repeats R] [--renders DIR] [--max-leaf K] [--sah-block B]\n"
          "             [--json out.json] [--csv out.csv]\n"
          "Hybrid BVHs (neural top from --model, and the greedy top) against Embree's builds over the whole\n"
          "scene, in one layout and traversal; Embree's rtcIntersect1 as the anchor. Rays on one thread.");
      return 0;
    }
    std::string dir = args.str("scenes", shared_scenes_dir());
    int width = int(args.integer("width", 640, 8, 8192)), height = int(args.integer("height", 360, 8, 8192));
    int paths = int(args.integer("paths", 2, 1, 64));
    int repeats = int(args.integer("repeats", 3, 1, 50));
    int depth = int(args.integer("depth", 4, 1, 10));
    BvhBuildOptions bvh_opts;
    bvh_opts.max_leaf = uint32_t(args.integer("max-leaf", bvh_opts.max_leaf, 1, 32));
    bvh_opts.sah_block = uint32_t(args.integer("sah-block", bvh_opts.sah_block, 1, 16));
    std::vector<SceneEntry> scenes = bench::selected_scenes(args, dir);
    std::unique_ptr<bench::NeuralBench> nb = bench::neural_from_args(args, "rt");
    TopBuilder neural = nb->top;
    double& ms_infer = nb->ms_infer;
    if (neural) depth = std::min(depth, nb->depth);
    json out;
    out["machine"] = {{"threads_available", thread_count()},
                      {"note", "builds on all threads; rays traced on one thread"},
                      {"embree", embree_version()}};
    out["config"] = {{"width", width},
                     {"height", height},
                     {"paths", paths},
                     {"repeats", repeats},
                     {"depth", depth},
                     {"model", args.str("model", "")},
                     {"inference", nb->inference},
                     {"max_leaf", bvh_opts.max_leaf},
                     {"sah_block", bvh_opts.sah_block}};
    std::ofstream csv;
    if (args.has("csv")) {
      csv.open(args.str("csv", ""));
      csv << "scene,bvh,quality,build_ms,sah_cost,references,primary_ms,diffuse_ms,primary_rays,diffuse_rays\n";
    }
    for (const SceneEntry& e : scenes) {
      std::fprintf(stderr, "%s: loading\n", e.file.c_str());
      Scene scene = load_gltf(e.path);
      const Mesh& mesh = scene.mesh;
      json js;
      js["scene"] = e.file;
      js["triangles"] = mesh.triangle_count();
      EmbreeScene embree(mesh);
      js["embree_scene_build_ms"] = embree.build_ms();

      // Builds.
      std::vector<Variant> vs;
      for (BvhQuality q : {BvhQuality::kHigh, BvhQuality::kMedium}) {
        std::vector<std::string> tops = {"full"};
        if (neural) tops.push_back("neural");
        tops.push_back("greedy");
        for (const std::string& top : tops) {
          std::fprintf(stderr, "%s: build %s/%s\n", e.file.c_str(), top.c_str(), to_string(q));
          RtBuildRequest req;
          req.builder = parse_builder(top);
          req.depth = depth;
          req.bvh = bvh_opts;
          req.bvh.quality = q;
          Variant v;
          v.name = top + "_" + to_string(q);
          v.rep = build_rt(mesh, req, top == "neural" ? neural : TopBuilder{});
          if (top == "neural") js["ms_inference_" + std::string(to_string(q))] = ms_infer;
          vs.push_back(std::move(v));
        }
      }
      for (Variant& v : vs) v.tracer = std::make_unique<BvhTracer>(v.rep.bvh, mesh);
      const Variant& base_high = vs[0];
      const Variant& hyb_high = vs[1];  // neural when a model is given, else greedy

      // Rays: primary of both views, then the diffuse waves of the path tracer (baseline hits).
      std::vector<Ray> primary, diffuse;
      RenderOptions ro;
      ro.width = width, ro.height = height, ro.paths_per_pixel = paths, ro.keep_rays = true;
      std::vector<Camera> views = scene_views(scene);
      json render_check = json::array();
      for (size_t vi = 0; vi < views.size(); ++vi) {
        auto trace_base = [&](const std::vector<Ray>& r, std::vector<Hit>& h) { base_high.tracer->intersect(r, h); };
        auto trace_hyb = [&](const std::vector<Ray>& r, std::vector<Hit>& h) { hyb_high.tracer->intersect(r, h); };
        RenderResult rb = render(mesh, views[vi], ro, trace_base);
        RenderResult rh = render(mesh, views[vi], ro, trace_hyb);
        render_check.push_back({{"view", views[vi].name}, {"identical", rb.rgb == rh.rgb}});
        if (args.has("renders")) {  // a small image per view through the hybrid, to look at
          RenderOptions so;
          so.width = 320, so.height = 180, so.paths_per_pixel = 4;
          RenderResult small = render(mesh, views[vi], so, trace_hyb);
          // An inside view of a closed object sees no sky at all: a black image, not written.
          if (*std::max_element(small.rgb.begin(), small.rgb.end()) > 0.0f)
            write_png(
                args.str("renders", "") + "/" + e.file.substr(0, e.file.find('.')) + "_" + views[vi].name + ".png",
                small);
        }
        for (RayWave& w : rb.waves) {
          auto& dst = w.bounce == 0 ? primary : diffuse;
          dst.insert(dst.end(), w.kept.begin(), w.kept.end());
        }
      }
      js["render_identical"] = render_check;
      js["rays"] = {{"primary", primary.size()}, {"diffuse", diffuse.size()}};
      std::fprintf(stderr, "%s: %zu primary, %zu diffuse rays\n", e.file.c_str(), primary.size(), diffuse.size());

      // Correctness over every ray.
      std::vector<Ray> all = primary;
      all.insert(all.end(), diffuse.begin(), diffuse.end());
      std::vector<Hit> hh, hb;
      hyb_high.tracer->intersect(all, hh);
      base_high.tracer->intersect(all, hb);
      size_t differ = 0;
      for (size_t i = 0; i < all.size(); ++i) differ += hh[i].tri != hb[i].tri || hh[i].t != hb[i].t;
      EmbreeAgreement a = compare_with_embree(mesh, embree, all, hh);
      js["check"] = {{"rays", a.rays},
                     {"hits", a.hits},
                     {"hit_miss_vs_embree", a.hit_miss},
                     {"far_vs_embree", a.far},
                     {"far_strict_vs_embree", a.far_strict},
                     {"ties_vs_embree", a.ties},
                     {"other_triangle_vs_embree", a.other_triangle},
                     {"hybrid_vs_baseline_differ", differ}};
      hh.clear(), hb.clear();

      // Timing, one thread, same rays for everyone: each repeat traces both ray sets through every
      // BVH and through Embree, starting one further on each time; ratios are taken per repeat.
      json jv;
      std::vector<Hit> hits;
      std::vector<std::function<void(int)>> runs;
      for (Variant& v : vs) {
        runs.push_back([&](int) { v.tracer->intersect(primary, hits, 1); });
        runs.push_back([&](int) { v.tracer->intersect(diffuse, hits, 1); });
      }
      Hit one;
      for (const std::vector<Ray>* rays : {&primary, &diffuse})
        runs.push_back([&, rays](int) {
          for (const Ray& r : *rays) one = embree.intersect(r);
        });
      auto ms = bench::time_interleaved(repeats, runs);
      for (size_t k = 0; k < vs.size(); ++k) {
        const Variant& v = vs[k];
        json j = build_json(v.rep);
        j["primary_ms"] = bench::median(ms[2 * k]);
        j["diffuse_ms"] = bench::median(ms[2 * k + 1]);
        // The work behind the times (deterministic): per ray, inner nodes entered, leaves and
        // triangles tested (a 4-wide test counts its real triangles).
        for (const auto& [kind, rays] :
             {std::pair<const char*, const std::vector<Ray>*>{"primary", &primary}, {"diffuse", &diffuse}}) {
          TraversalStats st;
          for (const Ray& r : *rays) (void)v.tracer->intersect(r, &st);
          double n = double(std::max<uint64_t>(st.rays, 1));
          j["work_per_ray"][kind] = {{"nodes", double(st.nodes) / n},
                                     {"leaves", double(st.leaves) / n},
                                     {"triangles", double(st.triangles) / n}};
        }
        jv[v.name] = j;
        if (csv)
          csv << e.file << "," << to_string(v.rep.request.builder) << "," << to_string(v.rep.request.bvh.quality) << ","
              << j["ms_build"].get<double>() << "," << v.rep.cost.normalised << "," << v.rep.bvh.prim_indices.size()
              << "," << j["primary_ms"].get<double>() << "," << j["diffuse_ms"].get<double>() << "," << primary.size()
              << "," << diffuse.size() << "\n";
      }
      size_t ke = 2 * vs.size();
      js["embree_rtcIntersect1"] = {{"primary_ms", bench::median(ms[ke])}, {"diffuse_ms", bench::median(ms[ke + 1])}};
      js["bvhs"] = jv;
      auto index_of = [&](const std::string& name) {
        for (size_t k = 0; k < vs.size(); ++k)
          if (vs[k].name == name) return k;
        return vs.size();
      };
      json ratios;
      for (const char* q : {"high", "medium"})
        for (const char* top : {"neural", "greedy"}) {
          std::string h = std::string(top) + "_" + q, b = std::string("full_") + q;
          size_t kh = index_of(h), kb = index_of(b);
          if (kh == vs.size() || kb == vs.size()) continue;
          ratios[h] = {{"primary", bench::median_ratio(ms[2 * kh], ms[2 * kb])},
                       {"diffuse", bench::median_ratio(ms[2 * kh + 1], ms[2 * kb + 1])},
                       {"sah_cost", jv[h]["sah_cost"].get<double>() / jv[b]["sah_cost"].get<double>()}};
          for (const char* kind : {"primary", "diffuse"})
            for (const char* w : {"nodes", "triangles"})
              ratios[h][std::string(w) + "_" + kind] =
                  jv[h]["work_per_ray"][kind][w].get<double>() / jv[b]["work_per_ray"][kind][w].get<double>();
        }
      js["hybrid_over_baseline"] = ratios;
      size_t kf = index_of("full_high");
      std::vector<double> ours_t, emb_t;
      for (int r = 0; r < repeats; ++r) {
        ours_t.push_back(ms[2 * kf][size_t(r)] + ms[2 * kf + 1][size_t(r)]);
        emb_t.push_back(ms[ke][size_t(r)] + ms[ke + 1][size_t(r)]);
      }
      js["ours_over_embree_time"] = bench::median_ratio(ours_t, emb_t);
      std::fprintf(stderr, "%s: %s\n", e.file.c_str(), ratios.dump().c_str());
      std::fprintf(stderr, "%s: check %s, ours/embree time %.2f\n", e.file.c_str(), js["check"].dump().c_str(),
                   js["ours_over_embree_time"].get<double>());
      out["scenes"].push_back(js);
      if (args.has("json")) {  // written after every scene, so a long run leaves its results
        std::ofstream f(args.str("json", ""));
        f << out.dump(2) << "\n";
      }
    }
    if (!args.has("json")) std::cout << out.dump(2) << "\n";
    return 0;
  } catch (const std::exception& ex) {
    std::fprintf(stderr, "nkd_bench_rt: error: %s\n", ex.what());
    return 1;
  }
}
