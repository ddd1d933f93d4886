// SPDX-License-Identifier: MIT
#include "nkd_rt.h"

#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "nkd/app/args.h"
#include "nkd/app/neural_flags.h"
#include "nkd/bvh/embree_scene.h"
#include "nkd/bvh/pipeline.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/mesh.h"
#include "nkd/io/file.h"
#include "nkd/io/gltf.h"
#include "nkd/io/npy.h"
#include "nkd/nkd_rt.h"
#include "nkd/render/path_tracer.h"

using nlohmann::json;

namespace nkd::cli {

const char* kRtCommands =
    "  render SCENE [--out image.png] [--view N|NAME] [--width W] [--height H] [--paths P] [--bounces B]\n"
    "        [BVH options] [--threads T] [--json]\n"
    "  trace SCENE --rays rays.npy --out hits.npy [--out-tri tri.npy] [--any] [BVH options] [--threads T] [--json]\n"
    "BVH options: --builder neural|greedy|binned|oracle|full|embree (default neural) [--model M.nkdm]\n"
    "        [--inference recursive|greedy] [--device SELECTOR] [--depth D] [--samples M] [--seed S]\n"
    "        [--quality high|medium] [--leaves bvh|scene] [--max-leaf K] [--split-capacity C]\n";

const char* kRtNotes =
    "render/trace: hybrids put a top k-d tree (neural from the SAH model, depth by the policy, or\n"
    "greedy/binned/oracle on M triangle samples) over leaves built by Embree's rtcBuildBVH at\n"
    "--quality (high: spatial splits; medium: binned SAH); 'full' is that Embree build over the whole\n"
    "scene; 'embree' is Embree's own scene and rtcIntersect1 (the reference). --leaves scene: below\n"
    "a hybrid's top, its cells partition the triangles by centroid, one Embree scene per cell\n"
    "(Embree's native build) under one scene of their instances, traced by rtcIntersect1 (faster\n"
    "to build at high, no SAH cost reported). --split-capacity: high's spatial-split budget per\n"
    "Embree build, extra references x its references (default 0.2, Embree's own). render: path tracing\n"
    "with B diffuse bounces (default 4) from the scene's glTF cameras or automatic views ('outside',\n"
    "'inside'), P paths per pixel, PNG output, ray time per bounce. trace: rays float32 (N, 6) =\n"
    "origin, direction (tnear 0, tfar inf); --out: hit distance float32 (N, 1), inf on a miss;\n"
    "--out-tri (default: --out with _tri before .npy): triangle index int64 (N, 1) in the order the\n"
    "loader reads the scene (nkd info counts them), -1 on a miss; --any: occlusion only, distance\n"
    "0 for occluded rays.\n";

namespace {

const std::set<std::string> kBvhOptions = {"builder", "model",   "inference", "device",   "depth",   "samples",
                                           "seed",    "quality", "leaves",    "max-leaf", "threads", "split-capacity"};

// The BVH of the BVH options (RayScene, nkd/nkd_rt.h), its report printed unless `quiet`.
struct Backend {
  std::unique_ptr<RayScene> scene;
  json info;
  void trace(const std::vector<Ray>& rays, std::vector<Hit>& hits) const { scene->intersect(rays, hits); }
  void occluded(const std::vector<Ray>& rays, std::vector<uint8_t>& occ) const { scene->occluded(rays, occ); }
};

std::unique_ptr<Backend> make_backend(const Args& args, const Scene& scene, bool quiet) {
  RayOptions o;
  o.builder = builder_flag(args, "rays", Builder::kNeural, kRayBuilders);
  const Builder b = o.builder;
  if (args.has("threads")) set_thread_count(int(args.integer("threads", 0, 1, 1024)));
  try {
    o.quality = parse_bvh_quality(args.str("quality", "high"));
    o.leaves = parse_ray_leaves(args.str("leaves", "bvh"));
  } catch (const InvalidArgument& e) {
    throw UsageError(e.what());
  }
  o.max_leaf = uint32_t(args.integer("max-leaf", 8, 1, 32));
  o.split_capacity = args.real("split-capacity", RayOptions{}.split_capacity, 0.0, kMaxSplitCapacity);
  o.depth = int(args.integer("depth", -1, -1, b == Builder::kOracle ? 6 : 12));
  o.samples = size_t(args.integer("samples", 2048, 1, 1 << 24));
  o.seed = uint64_t(args.integer("seed", 1, 0, 1ll << 62));
  o.model = args.str("model", "");
  o.inference = inference_flag(args);
  Device device(args.str("device", ""));
  auto be = std::make_unique<Backend>();
  be->scene = std::make_unique<RayScene>(scene.mesh, o, &device, scene.path);
  be->info = json::parse(be->scene->report_json());
  if (!quiet && be->info.contains("neural"))
    std::printf("neural top        %s: %s\n", be->info["neural"]["used"].get<bool>() ? "yes" : "no",
                be->info["neural"]["reason"].get<std::string>().c_str());
  return be;
}

void print_backend(const json& i) {
  std::printf("bvh               %s", i["builder"].get<std::string>().c_str());
  if (i.contains("sah_cost"))
    std::printf(" (%s quality, SAH cost %.5g, %zu nodes, %zu references, depth %d)",
                i["quality"].get<std::string>().c_str(), i["sah_cost"].get<double>(), i["nodes"].get<size_t>(),
                i["references"].get<size_t>(), i["depth"].get<int>());
  std::printf("\nbuild ms          %.2f", i["ms_build"].get<double>());
  if (i.contains("ms") && i.value("expansion", "") == "scene")
    std::printf(" = top %.2f + distribute %.2f + leaf scenes %.2f (duplication %.2f %%)", i["ms"]["top"].get<double>(),
                i["ms"]["distribute"].get<double>(), i["ms"]["leaf_builds"].get<double>(),
                100.0 * i["duplication"].get<double>());
  else if (i.contains("ms"))
    std::printf(" = top %.2f + distribute/clip %.2f + leaf builds %.2f + assemble %.2f (duplication %.2f %%)",
                i["ms"]["top"].get<double>(), i["ms"]["distribute_clip"].get<double>(),
                i["ms"]["leaf_builds"].get<double>(), i["ms"]["assemble"].get<double>(),
                100.0 * i["duplication"].get<double>());
  std::printf("\n");
}

}  // namespace

int cmd_render(int argc, char** argv) {
  std::set<std::string> opts = kBvhOptions;
  opts.insert({"out", "view", "width", "height", "paths", "bounces"});
  Args args(argc, argv, 2, {"json"}, opts);
  if (args.positional().size() != 1) throw UsageError("render: expected one scene file");
  check_not_an_input(args.str("out", "render.png"), {args.positional()[0], args.str("model", "")}, "--out");
  Scene scene = load_gltf(args.positional()[0]);
  RenderOptions ro;
  ro.width = int(args.integer("width", ro.width, 1, 16384));
  ro.height = int(args.integer("height", ro.height, 1, 16384));
  ro.paths_per_pixel = int(args.integer("paths", ro.paths_per_pixel, 1, 4096));
  ro.bounces = int(args.integer("bounces", ro.bounces, 0, 64));
  ro.seed = uint64_t(args.integer("seed", 1, 0, 1ll << 62));
  std::vector<Camera> views = scene_views(scene);
  std::string view = args.str("view", "0");
  const Camera* cam = nullptr;
  for (size_t i = 0; i < views.size(); ++i)
    if (views[i].name == view || std::to_string(i) == view) cam = &views[i];
  if (!cam) {
    std::string names;
    for (size_t i = 0; i < views.size(); ++i) names += (i ? ", " : "") + std::to_string(i) + " = " + views[i].name;
    throw UsageError("render: no view '" + view + "' (this scene has " + names + ")");
  }
  auto be = make_backend(args, scene, args.flag("json"));
  RenderResult r = render(scene.mesh, *cam, ro,
                          [&](const std::vector<Ray>& rays, std::vector<Hit>& hits) { be->trace(rays, hits); });
  std::string out = args.str("out", "render.png");
  write_png(out, r);
  json waves = json::array();
  for (const RayWave& w : r.waves)
    waves.push_back(
        {{"bounce", w.bounce}, {"rays", w.rays}, {"ms", w.ms}, {"rays_per_s", double(w.rays) / (w.ms / 1e3)}});
  json j = {{"scene", scene.path},    {"triangles", scene.mesh.triangle_count()},
            {"view", cam->name},      {"width", ro.width},
            {"height", ro.height},    {"paths_per_pixel", ro.paths_per_pixel},
            {"bounces", ro.bounces},  {"threads", thread_count()},
            {"bvh", be->info},        {"waves", waves},
            {"rays", r.rays()},       {"ms_rays", r.ms_rays()},
            {"ms_total", r.ms_total}, {"image", out}};
  if (args.flag("json")) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("scene             %s (%zu triangles), view %s, %dx%d, %d paths/pixel, %d bounces, %d threads\n",
              scene.path.c_str(), scene.mesh.triangle_count(), cam->name.c_str(), ro.width, ro.height,
              ro.paths_per_pixel, ro.bounces, thread_count());
  print_backend(be->info);
  for (const RayWave& w : r.waves)
    std::printf("bounce %d          %8zu rays %9.2f ms  %.3g rays/s\n", w.bounce, w.rays, w.ms,
                double(w.rays) / (w.ms / 1e3));
  std::printf("total             %zu rays in %.2f ms (render %.2f ms) -> %s\n", r.rays(), r.ms_rays(), r.ms_total,
              out.c_str());
  return 0;
}

int cmd_trace(int argc, char** argv) {
  std::set<std::string> opts = kBvhOptions;
  opts.insert({"rays", "out", "out-tri"});
  Args args(argc, argv, 2, {"json", "any"}, opts);
  if (args.positional().size() != 1) throw UsageError("trace: expected one scene file");
  if (!args.has("rays")) throw UsageError("trace: --rays rays.npy is required");
  if (!args.has("out")) throw UsageError("trace: --out hits.npy is required");
  // As numpy's save does, a name without .npy gets the extension.
  std::string out = with_npy(args.str("out", "")),
              out_tri = args.has("out-tri") ? with_npy(args.str("out-tri", "")) : "";
  if (out_tri.empty()) out_tri = out.substr(0, out.size() - 4) + "_tri.npy";
  std::string rays_path = args.str("rays", "");
  for (const auto& [o, flag] : {std::pair<std::string, std::string>{out, "--out"}, {out_tri, "--out-tri"}})
    check_not_an_input(o, {args.positional()[0], rays_path, args.str("model", "")}, flag);
  if (out == out_tri) throw UsageError("trace: --out and --out-tri name the same file");
  Scene scene = load_gltf(args.positional()[0]);
  std::string note;
  std::vector<float> raw = load_npy_float32(rays_path, 6, &note);
  print_conversion(rays_path, note);
  size_t zero_dir = 0;
  const std::vector<Ray> rays =
      rays_from_rows(raw.data(), raw.size() / 6, 0.0f, std::numeric_limits<float>::infinity(), rays_path, &zero_dir);
  if (zero_dir > 0) {
    size_t first = 0;
    while (rays[first].dir != Vec3(0.0f)) ++first;
    std::fprintf(stderr, "nkd: warning: %s: %zu rows have a zero direction (they miss), the first is row %zu\n",
                 rays_path.c_str(), zero_dir, first);
  }
  auto be = make_backend(args, scene, args.flag("json"));
  Timer t;
  std::vector<float> dist(rays.size());
  std::vector<int64_t> tri(rays.size(), -1);
  size_t hits = 0;
  if (args.flag("any")) {
    std::vector<uint8_t> occ;
    be->occluded(rays, occ);
    for (size_t i = 0; i < rays.size(); ++i) {
      dist[i] = occ[i] ? 0.0f : std::numeric_limits<float>::infinity();
      hits += occ[i];
    }
  } else {
    std::vector<Hit> h;
    be->trace(rays, h);
    for (size_t i = 0; i < rays.size(); ++i) {
      dist[i] = h[i].t;
      if (h[i].hit()) tri[i] = int64_t(h[i].tri), ++hits;
    }
  }
  double ms = t.ms();
  save_npy_float32(out, dist, rays.size(), 1);
  if (!args.flag("any")) save_npy_int64(out_tri, tri, rays.size(), 1);
  json j = {{"scene", scene.path},
            {"triangles", scene.mesh.triangle_count()},
            {"rays", rays.size()},
            {"hits", hits},
            {"zero_direction_rays", zero_dir},
            {"mode", args.flag("any") ? "any" : "closest"},
            {"threads", thread_count()},
            {"bvh", be->info},
            {"ms", ms},
            {"rays_per_s", double(rays.size()) / (ms / 1e3)},
            {"out", out}};
  if (!args.flag("any")) j["out_tri"] = out_tri;
  if (args.flag("json")) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("scene             %s (%zu triangles)\n", scene.path.c_str(), scene.mesh.triangle_count());
  print_backend(be->info);
  std::printf("rays              %zu from %s, %zu hit (%s), %d threads\n", rays.size(), rays_path.c_str(), hits,
              args.flag("any") ? "any hit" : "closest hit", thread_count());
  std::printf("trace time        %.2f ms (%.3g rays/s)\n", ms, double(rays.size()) / (ms / 1e3));
  std::printf("written           %s%s%s\n", out.c_str(), args.flag("any") ? "" : ", ",
              args.flag("any") ? "" : out_tri.c_str());
  return 0;
}

}  // namespace nkd::cli
