// SPDX-License-Identifier: MIT
// nkd's public facade: the calls a program (the CLI, the benches, the Python module, yours) makes.
//
//   nkd::Device device;                                  // OpenCL device, programs built once
//   nkd::PointTree tree(points, {/*builder*/ nkd::Builder::kNeural}, &device);
//   tree.knn(queries, 8, ids, dist2);                     // exact; ties go to the lower index
//   tree.save("pts.nkdt");                                // nkd::PointTree::load(points, "pts.nkdt")
//   nkd::Model model = nkd::Model::load("models/nn_vvh_d5.nkdm");
//   nkd::KdTree top = model.infer_top(device, samples);   // the top tree alone (paper §4.3)
//
// Ray tracing (BVHs, Embree) is in nkd/nkd_rt.h, library nkd::rt. The headers below this one
// (nkd/kdtree, nkd/query, ...) stay available for what the facade does not cover.
//
// Errors: every call throws an nkd::Error (core/error.h): InputError names the file or array and
// the problem, InvalidArgument a bad option, cl::ClError an OpenCL failure. Nothing here prints.
// Threads: a `threads` option of 0 uses thread_count() (NKD_THREADS, else every core); > 0 sets
// it for that call only (ScopedThreads). A PointTree or RayScene answers from many threads at once;
// a Device serialises the neural inferences run on it.
#pragma once
#include <cstdint>
#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "nkd/cl/context.h"
#include "nkd/core/bbox.h"
#include "nkd/io/gltf.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/kdtree.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/model.h"
#include "nkd/neural/policy.h"
#include "nkd/query/point_index.h"

namespace nkd {

/// The library's version, "major.minor.patch".
const char* version();

/// An OpenCL device for the neural builder, with its compiled programs: they are built (or loaded
/// from the on-disk cache, cl/context.h) once per Device, so later builds on it pay no program build.
/// The OpenCL context is created on first use (or by start()), so a Device costs nothing until a
/// neural top runs on it.
class Device {
 public:
  /// selector "": NKD_CL_DEVICE, else PYOPENCL_CTX ("P" or "P:D"), else the first CPU device.
  /// Otherwise "P:D" (indices) or a case-insensitive substring of "platform device".
  explicit Device(const std::string& selector = "");
  /// Shares a caller's context and queue (a pyopencl one, say), retained for the Device's life.
  Device(cl_context context, cl_command_queue queue);
  ~Device();
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  /// The process's default Device (selector "").
  static Device& shared();

  /// Starts creating the context on another thread (PoCL takes milliseconds), to overlap it with
  /// loading the input; context() waits for it. Errors surface in context().
  void start();
  /// The OpenCL context (created here unless started). Hold lock() while using it: a Device is
  /// used by one call at a time.
  cl::Context& context();
  const cl::DeviceInfo& info() { return context().info(); }
  std::unique_lock<std::mutex> lock();

 private:
  std::string selector_;
  std::mutex init_, use_;
  std::future<std::unique_ptr<cl::Context>> pending_;
  std::unique_ptr<cl::Context> ctx_;
};

/// A trained model (.nkdm, neural/model.h): per-level encoders for one task and cost.
class Model {
 public:
  /// Throws InputError naming the file and the problem. `task` ("" any, "nn", "rt") must match.
  static Model load(const std::string& path, const std::string& task = "");
  /// The shipped model of a task (bundled_model_path).
  static Model bundled(Task task);

  const std::string& path() const { return path_; }
  Task task() const;
  int depth() const { return model_->config.depth; }
  const NeuralConfig& config() const { return model_->config; }
  const NeuralModel& model() const { return *model_; }

  /// The top tree the model infers over `samples` (world space) in `box` (empty: the samples'
  /// bounds), depth <= depth() (-1: the model's depth). Leaves own nothing (populate_* fills them).
  KdTree infer_top(Device& device, const std::vector<Vec3>& samples, int depth = -1,
                   Inference mode = Inference::kRecursive, const Bounds& box = Bounds()) const;

 private:
  std::shared_ptr<const NeuralModel> model_;
  std::string path_;
};

/// The neural top builder set up on an OpenCL context, as every neural build uses it: the model
/// checked against the task and cost, the depth policy's choice, the network on the device.
/// Where the policy declines the model (choice.neural false) `top` is empty and the build is the
/// greedy builder on every primitive (builder "full"): see apply_choice.
struct NeuralTop {
  std::unique_ptr<NeuralCl> net;
  TopBuilder top;
  NeuralChoice choice;
  std::string model_path;
  Inference inference = Inference::kRecursive;
  std::string device;           ///< the device's name, where the model runs
  double ms_program_build = 0;  ///< the network's program build (0 when its programs were built)
  double ms_infer = 0;          ///< written by every call of `top`
  /// {"model", "inference", "used", "depth", "reason"[, "device", "ms_program_build"], "ms_inference"}.
  std::string info_json() const;
};
/// `model_path` "" is the task's bundled model. `depth_override` >= 0 forces the depth. The device's
/// context is created only when the policy takes the model. Hold device.lock() while `top` runs.
std::unique_ptr<NeuralTop> make_neural_top(Device& device, Task task, CostKind cost, const std::string& model_path,
                                           Inference inference, size_t primitives, int depth_override);

/// Makes `req` what the neural top's choice asks for: its depth and, for nn, the check; where the
/// policy declined the model, the greedy builder on every primitive (builder "full", no check).
/// Returns the top builder to pass to run_build (empty for "full").
TopBuilder apply_choice(const NeuralTop& neural, BuildRequest& req);

/// The builders of a k-d tree (every one but kEmbree), in the order the help lists them.
inline const std::vector<Builder> kTreeBuilders = {Builder::kNeural, Builder::kGreedy, Builder::kBinned,
                                                   Builder::kOracle, Builder::kFull};

/// Options of a k-d tree build (nkd build's flags).
struct TreeOptions {
  Builder builder = Builder::kNeural;  ///< kFull: the greedy builder on all primitives; not kEmbree
  std::string model;                   ///< neural: .nkdm file; "" the bundled model of the task
  int depth = -1;                      ///< top-tree depth; -1: the policy (neural) or the task default
  size_t samples = 2048;               ///< M, the samples the top builder sees
  uint64_t seed = 1;
  Inference inference = Inference::kRecursive;
  SplitSearch expansion = SplitSearch::kFast;
  uint32_t bucket = kDefaultBucket;  ///< nn: leaves hold up to this many points
  /// nn: the top check on this many points (check.h); -1: 8192 for a neural top the policy
  /// accepted, 0 otherwise; kCheckEveryPoint (policy.h), or any count at or above the points:
  /// every point, the best pruning of the top.
  long long check = -1;
  /// nn: how the check prices its subsample's trees (BuildRequest::check_pricing).
  CheckPricing check_pricing = CheckPricing::kExpansion;
  int threads = 0;  ///< 0: thread_count()
};

/// A k-d tree build of a scene (nn: `points` area-weighted surface samples; rt: its triangles),
/// with the report nkd build --json prints.
struct KdTreeBuild {
  BuildReport report;
  std::string report_json;
  std::vector<Vec3> points;  ///< nn: the points the tree is over
};
KdTreeBuild build_kdtree(const Scene& scene, Task task, const TreeOptions& options = {}, Device* device = nullptr,
                         size_t points = 1000000);

/// nkd build --json's report of a build (without the set-up and neural parts the caller adds).
std::string build_report_json(const BuildReport& r);

/// An exact nearest-neighbour index: a VVH k-d tree over a point set (any builder) and its
/// queries. Distances are squared float32, summed as ((dx*dx + dy*dy) + dz*dz); results are ordered
/// by (distance, index), so answers do not depend on the tree.
class PointTree {
 public:
  /// Builds over `points` (validated: finite, within kMaxCoordinate; errors name `source`).
  /// `device`: where a neural top is inferred (Device::shared() when null).
  PointTree(const std::vector<Vec3>& points, const TreeOptions& options = {}, Device* device = nullptr,
            const std::string& source = "<points>");
  /// A tree saved by save() over these points. The file's fingerprint must match them (InputError
  /// otherwise); with `trust`, a file without one is accepted when it covers each point once.
  static PointTree load(const std::vector<Vec3>& points, const std::string& path, bool trust = false,
                        const std::string& source = "<points>");
  /// .nkdt with the points' fingerprint (io/tree_file.h), written atomically.
  void save(const std::string& path) const;

  size_t size() const { return index_->size(); }
  const KdTree& tree() const { return index_->tree(); }
  const PointIndex& index() const { return *index_; }
  /// nkd build --json's report plus "ms": {"setup", "build_with_setup"} and "neural"; for a
  /// loaded tree {"loaded": path}.
  const std::string& report_json() const { return report_; }

  // Batches, threaded over the queries (`threads` as in TreeOptions), results in query order.
  /// Population of each query's leaf.
  std::vector<uint32_t> locate(const std::vector<Vec3>& qs, int threads = 0) const;
  /// Row-major qs.size() x k (1 <= k <= kMaxK); rows with fewer than k points padded with
  /// UINT32_MAX and +inf.
  void knn(const std::vector<Vec3>& qs, int k, std::vector<uint32_t>& ids, std::vector<float>& dist2,
           int threads = 0) const;
  /// Points within r (closed ball, d^2 <= r^2) of each query, ascending by (distance, index):
  /// query i's are [offsets[i], offsets[i + 1]) of ids and dist2.
  void radius(const std::vector<Vec3>& qs, float r, std::vector<uint64_t>& offsets, std::vector<uint32_t>& ids,
              std::vector<float>& dist2, int threads = 0) const;
  std::vector<uint32_t> radius_count(const std::vector<Vec3>& qs, float r, int threads = 0) const;

 private:
  PointTree() = default;
  std::unique_ptr<PointIndex> index_;
  std::string report_;
};

}  // namespace nkd
