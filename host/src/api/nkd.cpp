// SPDX-License-Identifier: MIT
// The facade (nkd/nkd.h): the CLI's set-up of a build, as a library.
#include "nkd/nkd.h"

#include <algorithm>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/mesh.h"
#include "nkd/io/tree_file.h"

using nlohmann::json;

namespace nkd {

const char* version() { return "0.1.0"; }

namespace {

// Device selector "": NKD_CL_DEVICE (cl::Context reads it), else PYOPENCL_CTX as pyopencl reads
// it ("P" is platform P's first device), else the first CPU device.
std::string default_selector() {
  if (std::getenv("NKD_CL_DEVICE")) return "";
  const char* py = std::getenv("PYOPENCL_CTX");
  if (!py || !*py) return "";
  std::string s = py;
  return s.find(':') == std::string::npos ? s + ":0" : s;
}

}  // namespace

Device::Device(const std::string& selector) : selector_(selector.empty() ? default_selector() : selector) {}
Device::Device(cl_context context, cl_command_queue queue) : ctx_(std::make_unique<cl::Context>(context, queue)) {}
Device::~Device() {
  if (pending_.valid()) pending_.wait();
}

Device& Device::shared() {
  static Device d;
  return d;
}

void Device::start() {
  std::lock_guard<std::mutex> g(init_);
  if (ctx_ || pending_.valid()) return;
  pending_ = std::async(std::launch::async, [s = selector_] { return std::make_unique<cl::Context>(s); });
}

cl::Context& Device::context() {
  std::lock_guard<std::mutex> g(init_);
  if (!ctx_) ctx_ = pending_.valid() ? pending_.get() : std::make_unique<cl::Context>(selector_);
  return *ctx_;
}

std::unique_lock<std::mutex> Device::lock() { return std::unique_lock<std::mutex>(use_); }

Model Model::load(const std::string& path, const std::string& task) {
  Model m;
  m.model_ = std::make_shared<const NeuralModel>(load_model(path, task));
  m.path_ = path;
  return m;
}

Model Model::bundled(Task task) { return load(bundled_model_path(to_string(task)), to_string(task)); }

Task Model::task() const { return parse_task(model_->task); }

KdTree Model::infer_top(Device& device, const std::vector<Vec3>& samples, int depth, Inference mode,
                        const Bounds& box) const {
  if (samples.empty()) throw InvalidArgument("infer_top: no samples");
  validate_points(samples, "<samples>");
  const Bounds b = !box.is_empty() ? box : bounds_of(samples);
  const int d = depth < 0 ? model_->config.depth : depth;
  auto lock = device.lock();
  NeuralCl net(device.context(), model_->config, false, NeuralCl::Programs::kInference);
  net.set_params(model_->params);
  return infer_top_tree(net, samples, b, mode, d);
}

std::string NeuralTop::info_json() const {
  json j = {{"model", model_path},
            {"inference", inference == Inference::kRecursive ? "recursive" : "greedy"},
            {"used", choice.neural},
            {"reason", choice.reason}};
  if (net) {  // the depth of a top that was inferred (none where the policy declined the model)
    j["depth"] = choice.depth;
    j["device"] = device;
    j["ms_program_build"] = ms_program_build;
  }
  j["ms_inference"] = ms_infer;
  return j.dump();
}

std::unique_ptr<NeuralTop> make_neural_top(Device& device, Task task, CostKind cost, const std::string& model_path,
                                           Inference inference, size_t primitives, int depth_override) {
  auto nt = std::make_unique<NeuralTop>();
  nt->model_path = model_path.empty() ? bundled_model_path(to_string(task)) : model_path;
  nt->inference = inference;
  NeuralModel model = load_model(nt->model_path, to_string(task));
  if (model.config.cost.kind != cost)
    throw InputError(nt->model_path, std::string("model trained for ") + to_string(model.config.cost.kind) +
                                         ", build asks " + to_string(cost));
  nt->choice = choose_neural(task, primitives, model.config.depth, depth_override);
  if (nt->choice.neural) {
    cl::Context& ctx = device.context();
    nt->net = std::make_unique<NeuralCl>(ctx, model.config, false, NeuralCl::Programs::kInference);
    nt->net->set_params(model.params);
    nt->top = neural_top_builder(*nt->net, inference, &nt->ms_infer);
    nt->device = ctx.info().name;
    nt->ms_program_build = nt->net->ms_setup;
  }
  return nt;
}

TopBuilder apply_choice(const NeuralTop& neural, BuildRequest& req) {
  if (!neural.choice.neural) {
    req.builder = Builder::kFull;
    req.depth = -1;
    req.check = 0;
    return {};
  }
  req.depth = neural.choice.depth;
  if (req.task == Task::kNn) req.check = kCheckPointsNn;
  return neural.top;
}

namespace {

json final_split_json(const BuildReport& r) {
  const TopCostSplit& s = r.final_split;
  const double n = r.request.cost.cost_intersect * double(r.primitives), inv = n > 0 ? 1.0 / n : 0.0;
  std::vector<double> e = s.per_primitive;
  std::sort(e.begin(), e.end());
  const size_t h = e.size() / 2;
  double median = e.empty() ? 0.0 : e.size() % 2 ? e[h] : 0.5 * (e[h - 1] + e[h]);
  json leaves = json::array();
  auto box = [](const Bounds& b) {
    return b.is_empty() ? json() : json{b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z};
  };
  for (const TopCostSplit::Leaf& l : s.leaves)
    leaves.push_back(
        {{"count", l.count}, {"weight", l.weight}, {"cost", l.cost}, {"box", box(l.box)}, {"tight", box(l.tight)}});
  return {{"top_inner", s.inner * inv},
          {"leaves", leaves},
          {"expanded", s.expanded * inv},
          {"top_leaves_as_leaves", s.as_leaves * inv},
          {"per_primitive",
           {{"leaves", e.size()},
            {"min", e.empty() ? 0.0 : e.front()},
            {"median", median},
            {"max", e.empty() ? 0.0 : e.back()}}}};
}

// The request of `options`, with the neural top (when asked for) set up on `device`: what
// nkd build does after parsing its flags.
struct Prepared {
  BuildRequest req;
  std::unique_ptr<NeuralTop> neural;
  TopBuilder top;                     // the neural top (empty: the request's own builder)
  std::unique_lock<std::mutex> lock;  // the device, while the neural top may run
  double ms_setup = 0;
};

Prepared prepare(Task task, const TreeOptions& o, Device* device, size_t primitives) {
  if (o.builder == Builder::kEmbree)
    throw InvalidArgument("builder embree builds rays only (RayScene); a k-d tree takes " +
                          builder_names(kTreeBuilders));
  const bool oracle = o.builder == Builder::kOracle;
  if (o.depth < -1 || (oracle ? o.depth > 6 : o.depth > 16))
    throw InvalidArgument("depth " + std::to_string(o.depth) + " is beyond the builder's limit (" +
                          (oracle ? "6" : "16") + ")");
  if (o.samples < 1) throw InvalidArgument("samples must be at least 1");
  if (o.bucket < 1) throw InvalidArgument("bucket must be at least 1");
  if (o.check > 0 && (o.builder == Builder::kFull || task != Task::kNn))
    throw InvalidArgument(
        "check: the top check applies to the top tree of an nn build (not with builder full or task rt)");
  Timer t;
  Prepared p;
  p.req = make_request(task, o.builder);
  p.req.depth = o.depth;
  p.req.samples = o.samples;
  p.req.seed = o.seed;
  p.req.expansion = o.expansion;
  p.req.bucket = o.bucket;
  if (o.builder == Builder::kNeural) {
    Device& dev = device ? *device : Device::shared();
    p.lock = dev.lock();
    p.neural = make_neural_top(dev, task, p.req.cost.kind, o.model, o.inference, primitives, o.depth);
    p.top = apply_choice(*p.neural, p.req);
    if (!p.neural->choice.neural) p.lock = {};
  }
  if (o.check >= 0 && p.req.builder != Builder::kFull) p.req.check = size_t(o.check);
  p.req.check_pricing = o.check_pricing;
  p.ms_setup = t.ms();
  return p;
}

// The report of a build as nkd build --json prints it: with the set-up and the neural part.
std::string full_report(const Prepared& p, const BuildReport& r) {
  json j = json::parse(build_report_json(r));
  j["ms"]["setup"] = p.ms_setup;
  j["ms"]["build_with_setup"] = p.ms_setup + r.ms_build();
  if (p.neural) j["neural"] = json::parse(p.neural->info_json());
  return j.dump();
}

}  // namespace

std::string build_report_json(const BuildReport& r) {
  const BuildRequest& q = r.request;
  json split = q.builder != Builder::kFull && q.expand ? final_split_json(r) : json();
  json cost = {{"kind", to_string(q.cost.kind)}, {"ct", q.cost.cost_traversal}, {"ci", q.cost.cost_intersect}};
  if (q.cost.kind == CostKind::kVvh) cost["radius"] = q.cost.radius;
  return json{{"task", to_string(q.task)},
              {"builder", to_string(q.builder)},
              {"cost", cost},
              {"depth", q.depth},
              {"samples", q.samples},
              {"seed", q.seed},
              {"primitives", r.primitives},
              {"references", r.references},
              {"top",
               {{"cost_samples", r.top_cost_samples},
                {"cost_all", r.top_cost_all},
                {"nodes", r.top_nodes},
                {"kept_nodes", r.kept_top_nodes},
                {"leaves", r.top_leaves},
                {"depth", r.top_depth}}},
              {"final",
               {{"cost", r.final_cost},
                {"cost_abs", r.final_cost_abs},
                {"nodes", r.nodes},
                {"leaves", r.leaves},
                {"depth", r.depth}}},
              {"final_split", split},
              {"ms",
               {{"primitives", r.ms_primitives},
                {"samples", r.ms_samples},
                {"top", r.ms_top},
                {"check", r.ms_check},
                {"populate", r.ms_populate},
                {"expand", r.ms_expand},
                {"build", r.ms_build()}}},
              {"check",
               {{"points", std::min(q.check, r.primitives)},  // the points it ran on (--check all: every one)
                {"pricing", to_string(q.check_pricing)},
                {"cost_top", r.check_cost_top},
                {"cost_kept", r.check_cost},
                {"cost_greedy", r.check_cost_greedy},
                {"pruned", r.check_pruned},
                {"replaced", r.check_replaced}}}}
      .dump();
}

KdTreeBuild build_kdtree(const Scene& scene, Task task, const TreeOptions& options, Device* device, size_t points) {
  ScopedThreads threads(options.threads);
  if (points < 1) throw InvalidArgument("points must be at least 1");
  Prepared p = prepare(task, options, device, task == Task::kNn ? points : scene.mesh.triangle_count());
  p.req.nn_points = points;
  KdTreeBuild out;
  p.req.fingerprint = true;
  out.report = run_build(scene, p.req, p.top);
  out.report_json = full_report(p, out.report);
  return out;
}

PointTree::PointTree(const std::vector<Vec3>& points, const TreeOptions& options, Device* device,
                     const std::string& source) {
  ScopedThreads threads(options.threads);
  Prepared p = prepare(Task::kNn, options, device, points.size());
  p.req.nn_points = points.size();
  BuildReport r = run_build_points(points, p.req, p.top, source);
  p.lock = {};
  report_ = full_report(p, r);
  index_ = std::make_unique<PointIndex>(std::move(r.tree), points);
}

PointTree PointTree::load(const std::vector<Vec3>& points, const std::string& path, bool trust,
                          const std::string& source) {
  validate_points(points, source);
  PrimFingerprint stored;
  KdTree tree = load_tree(path, &stored);
  if (tree.kind != PrimKind::kPoints) throw InputError(path, "not a point tree (a ray-tracing tree?)");
  PointTree t;
  if (!trust) {
    check_tree_fingerprint(path, stored, fingerprint_points(points), source);
  } else if (const std::string problem = check_point_indices(tree, points.size()); !problem.empty()) {
    throw InputError(path, problem);
  }
  t.report_ = json{{"loaded", path}}.dump();
  t.index_ = std::make_unique<PointIndex>(std::move(tree), points);
  return t;
}

// The fingerprint is taken here, from the index's own copy of the points, so a build that is never
// saved does not hash its points.
void PointTree::save(const std::string& path) const { save_tree(tree(), path, fingerprint_points(index_->points())); }

std::vector<uint32_t> PointTree::locate(const std::vector<Vec3>& qs, int threads) const {
  ScopedThreads scoped(threads);
  return index_->locate_batch(qs);
}

void PointTree::knn(const std::vector<Vec3>& qs, int k, std::vector<uint32_t>& ids, std::vector<float>& dist2,
                    int threads) const {
  if (k < 1 || k > kMaxK)
    throw InvalidArgument("k = " + std::to_string(k) + " outside [1, " + std::to_string(kMaxK) + "]");
  ScopedThreads scoped(threads);
  index_->knn_batch(qs, k, ids, dist2);
}

std::vector<uint32_t> PointTree::radius_count(const std::vector<Vec3>& qs, float r, int threads) const {
  if (!(r >= 0)) throw InvalidArgument("radius must be >= 0 (got " + std::to_string(r) + ")");
  ScopedThreads scoped(threads);
  return index_->radius_count_batch(qs, r);
}

void PointTree::radius(const std::vector<Vec3>& qs, float r, std::vector<uint64_t>& offsets, std::vector<uint32_t>& ids,
                       std::vector<float>& dist2, int threads) const {
  if (!(r >= 0)) throw InvalidArgument("radius must be >= 0 (got " + std::to_string(r) + ")");
  ScopedThreads scoped(threads);
  // Chunks of queries searched in parallel into their own lists, then joined in query order.
  constexpr size_t kChunk = 1024;
  const size_t chunks = (qs.size() + kChunk - 1) / kChunk;
  std::vector<std::vector<Neighbor>> found(chunks);
  std::vector<std::vector<uint64_t>> counts(chunks);
  parallel_for_dynamic(chunks, 1, [&](size_t b, size_t e) {
    std::vector<Neighbor> one;
    for (size_t c = b; c < e; ++c)
      for (size_t i = c * kChunk; i < std::min(qs.size(), (c + 1) * kChunk); ++i) {
        index_->radius_search(qs[i], r, one);
        found[c].insert(found[c].end(), one.begin(), one.end());
        counts[c].push_back(one.size());
      }
  });
  offsets.assign(1, 0);
  offsets.reserve(qs.size() + 1);
  for (const auto& cs : counts)
    for (uint64_t n : cs) offsets.push_back(offsets.back() + n);
  ids.resize(offsets.back());
  dist2.resize(offsets.back());
  size_t at = 0;
  for (const auto& f : found)
    for (const Neighbor& n : f) ids[at] = n.index, dist2[at++] = n.dist2;
}

}  // namespace nkd
