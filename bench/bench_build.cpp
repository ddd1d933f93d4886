// SPDX-License-Identifier: MIT
// Build-time benchmarks of the core builders (issue 2, item 9) and of neural inference with the
// shipped models (issue 3). Run:
//   build/bin/nkd_bench_build --benchmark_out=bench_build.json --benchmark_out_format=json
//   build/bin/nkd_bench_build --benchmark_filter=NeuralInference --benchmark_repetitions=5
// NKD_CL_PROFILE=1 prints the kernels' summed wall times at the end.
// Scenes come from $NKD_SCENES or ../shared/scenes; NKD_BENCH_POINT_SCENE / NKD_BENCH_TRI_SCENE
// pick the files (default: the Stanford bunny for 1M surface samples, the Cessna for triangles).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <map>
#include <memory>
#include <string>

#include "nkd/cl/context.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/io/scenes.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/build_oracle.h"
#include "nkd/kdtree/populate.h"
#include "nkd/neural/model.h"

namespace {
using namespace nkd;

std::string scene_path(const char* env, const char* fallback) {
  if (const char* e = std::getenv(env)) return e;
  std::string dir = shared_scenes_dir();
  if (dir.empty()) throw InputError("../shared/scenes", "scene folder not found (set NKD_SCENES)");
  return dir + "/" + fallback;
}

const Scene& scene(const std::string& path) {
  static std::map<std::string, std::unique_ptr<Scene>> cache;
  auto& s = cache[path];
  if (!s) s = std::make_unique<Scene>(load_gltf(path));
  return *s;
}

const Scene& point_scene() { return scene(scene_path("NKD_BENCH_POINT_SCENE", "stanford_bunny.glb")); }
const Scene& tri_scene() { return scene(scene_path("NKD_BENCH_TRI_SCENE", "cessna_c172p.glb")); }

const std::vector<Vec3>& points_1m() {
  static std::vector<Vec3> p = sample_surface_area_weighted(point_scene().mesh, 1000000, 1);
  return p;
}

void report_tree(benchmark::State& st, const KdTree& t, size_t prims) {
  st.counters["nodes"] = double(t.nodes.size());
  st.counters["leaves"] = double(t.leaf_count());
  st.counters["depth"] = double(t.depth());
  st.counters["prims"] = double(prims);
  st.counters["threads"] = double(thread_count());
}

// Full greedy tree over 1M surface samples with cost `kind`; range(0) = 0 exact, else the bin count.
void greedy_points(benchmark::State& st, CostKind kind) {
  const auto& pts = points_1m();
  GreedyOptions o;
  if (st.range(0) > 0) {
    o.search = SplitSearch::kBinned;
    o.bins = int(st.range(0));
  }
  CostParams c;
  c.kind = kind;
  KdTree t;
  for (auto _ : st) {
    t = build_greedy_points(pts, c, o);
    benchmark::DoNotOptimize(t.nodes.data());
  }
  report_tree(st, t, pts.size());
  st.counters[kind == CostKind::kSah ? "sah_cost" : "vvh_cost"] =
      tree_cost(t, CostModel(c, bounds_of(pts)), pts.size()).normalised;
  st.SetLabel(st.range(0) ? "binned" : "exact");
}
// Bucketed VVH tree over 1M surface samples, the nn default: range(0) the split search (0 exact,
// 1 binned, 2 fast), range(1) the bucket size, range(2) the threads.
void BM_BucketVvhPoints(benchmark::State& st) {
  const auto& pts = points_1m();
  GreedyOptions o;
  o.search = st.range(0) == 0 ? SplitSearch::kExact : st.range(0) == 1 ? SplitSearch::kBinned : SplitSearch::kFast;
  o.min_leaf = uint32_t(st.range(1));
  set_thread_count(int(st.range(2)));
  CostParams c;
  KdTree t;
  for (auto _ : st) {
    t = build_greedy_points(pts, c, o);
    benchmark::DoNotOptimize(t.nodes.data());
  }
  report_tree(st, t, pts.size());
  set_thread_count(0);
  st.counters["vvh_cost"] = tree_cost(t, CostModel(c, bounds_of(pts)), pts.size()).normalised;
  st.SetLabel(st.range(0) == 0 ? "exact" : st.range(0) == 1 ? "binned" : "fast");
}
BENCHMARK(BM_BucketVvhPoints)
    ->ArgsProduct({{0, 1, 2}, {16}, {1, 2}})
    ->ArgsProduct({{2}, {8, 32}, {2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(5);

// The hybrid's populate step over 1M surface samples: a complete depth-5 fast VVH top of the same
// points (the shape a neural top has), with the leaves' bounds; range(0) = 1 also writes the
// expansion's point records (what nkd build does), range(1) the threads.
void BM_PopulatePoints(benchmark::State& st) {
  const auto& pts = points_1m();
  GreedyOptions o;
  o.search = SplitSearch::kFast;
  o.max_depth = 5;
  o.complete = true;
  static const KdTree top = build_greedy_points(pts, CostParams{}, o);
  set_thread_count(int(st.range(1)));
  for (auto _ : st) {
    std::vector<Bounds> tight;
    PointRecords records;
    KdTree t = populate_points(top, pts, &tight, st.range(0) ? &records : nullptr);
    benchmark::DoNotOptimize(t.prim_indices.data());
  }
  st.counters["threads"] = double(thread_count());
  set_thread_count(0);
  st.SetLabel(st.range(0) ? "with records" : "references only");
}
BENCHMARK(BM_PopulatePoints)
    ->ArgsProduct({{0, 1}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(10);

void BM_GreedyVvhPoints(benchmark::State& st) { greedy_points(st, CostKind::kVvh); }
void BM_GreedySahPoints(benchmark::State& st) { greedy_points(st, CostKind::kSah); }
BENCHMARK(BM_GreedyVvhPoints)
    ->Arg(0)
    ->Arg(12)
    ->Arg(32)
    ->Arg(64)
    ->Arg(256)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);
BENCHMARK(BM_GreedySahPoints)->Arg(0)->Arg(32)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

// Full greedy SAH k-d tree over the triangles (clipped per node), exact events or binned.
void BM_GreedySahTriangles(benchmark::State& st) {
  const Mesh& mesh = tri_scene().mesh;
  GreedyOptions o;
  if (st.range(0) > 0) {
    o.search = SplitSearch::kBinned;
    o.bins = int(st.range(0));
  }
  CostParams c;
  c.kind = CostKind::kSah;
  KdTree t;
  for (auto _ : st) {
    t = build_greedy_triangles(mesh, c, o);
    benchmark::DoNotOptimize(t.nodes.data());
  }
  report_tree(st, t, mesh.triangle_count());
  st.counters["sah_cost"] = tree_cost(t, CostModel(c, mesh.bounds()), mesh.triangle_count()).normalised;
}
BENCHMARK(BM_GreedySahTriangles)->Arg(0)->Arg(32)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

// Oracle top tree on M = 2048 samples, 16 bins; range(0) = depth, range(1) = 0 VVH / 1 SAH.
void BM_Oracle(benchmark::State& st) {
  static std::vector<Vec3> samples = subsample(points_1m(), 2048, 7);
  CostParams c;
  c.kind = st.range(1) ? CostKind::kSah : CostKind::kVvh;
  Bounds box = bounds_of(samples);
  CostModel cm(c, bounds_of(points_1m()));
  OracleOptions o;
  o.depth = int(st.range(0));
  o.bins = 16;
  OracleResult r;
  for (auto _ : st) {
    r = build_oracle(samples, box, cm, o);
    benchmark::DoNotOptimize(r.cost);
  }
  st.counters["cost"] = r.cost;
  st.counters["nodes_evaluated"] = double(r.nodes_evaluated);
  st.counters["memo_hits"] = double(r.memo_hits);
}
BENCHMARK(BM_Oracle)
    ->Args({2, 0})
    ->Args({3, 0})
    ->Args({4, 0})
    ->Args({2, 1})
    ->Args({3, 1})
    ->Args({4, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

// Neural inference of a top tree from M = 2048 samples with a shipped model (issue 3: "a few
// milliseconds"): range(0) = 0 nn_vvh_d5, 1 rt_sah_d4; range(1) = 0 recursive, 1 greedy.
void BM_NeuralInference(benchmark::State& st) {
  static std::vector<Vec3> samples = subsample(points_1m(), 2048, 7);
  const char* name = st.range(0) ? "models/rt_sah_d4.nkdm" : "models/nn_vvh_d5.nkdm";
  static std::map<std::string, std::unique_ptr<NeuralCl>> nets;
  static std::map<std::string, double> first_call;
  auto& net = nets[name];
  NeuralModel m = load_model(std::string(NKD_SOURCE_DIR) + "/" + name);
  if (!net) net = std::make_unique<NeuralCl>(cl::Context::shared(), m.config);  // builds the programs
  net->set_params(m.params);
  Inference mode = st.range(1) ? Inference::kGreedy : Inference::kRecursive;
  Bounds box = bounds_of(samples);
  // The first call of a mode in the process also creates its kernels and has the runtime set up
  // each launch shape (nkd build makes one call per process).
  const std::string key = std::string(name) + (st.range(1) ? " greedy" : " recursive");
  if (!first_call.count(key)) {
    Timer t0;
    infer_top_tree(*net, samples, box, mode, m.config.depth);
    first_call[key] = t0.ms();
  }
  KdTree t;
  double forward = 0;
  for (auto _ : st) {
    t = infer_top_tree(*net, samples, box, mode, m.config.depth);
    benchmark::DoNotOptimize(t.nodes.data());
    forward += net->ms_forward;
  }
  st.counters["nodes"] = double(t.nodes.size());
  st.counters["first_call_ms"] = first_call[key];
  // Recursive: the forward pass over the expanded tree (the rest reads it back and extracts the tree).
  if (mode == Inference::kRecursive) st.counters["forward_ms"] = forward / double(st.iterations());
  st.SetLabel(std::string(name) + (st.range(1) ? " greedy" : " recursive"));
}
BENCHMARK(BM_NeuralInference)
    ->Args({0, 0})
    ->Args({0, 1})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::AddCustomContext("threads", std::to_string(nkd::thread_count()));
  benchmark::AddCustomContext("point_scene", "stanford_bunny.glb (NKD_BENCH_POINT_SCENE)");
  benchmark::AddCustomContext("triangle_scene", "cessna_c172p.glb (NKD_BENCH_TRI_SCENE)");
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (std::getenv("NKD_CL_PROFILE")) nkd::cl::Context::shared().print_profile();
  return 0;
}
