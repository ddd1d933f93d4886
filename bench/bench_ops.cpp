// SPDX-License-Identifier: MIT
// nkd_bench_ops: every neural op alone, on the device (float, the path users run) and in the CPU
// reference, at the paper's size: one cloud of 2048 samples, a depth-4 VVH tree with the default
// encoder, the inputs taken from the reference's whole forward and backward (host/ref/op_cases.h,
// the cases and levels the op tests run). Names: op/<op>/device and op/<op>/reference. Each device
// iteration waits for the op's kernels (clFinish); one warm-up call first (PoCL compiles a kernel
// for each new launch size).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <memory>
#include <stdexcept>

#include "nkd/cl/context.h"
#include "op_cases.h"

using namespace nkd;
namespace cases = nkd::ref::cases;

namespace {

NeuralConfig bench_config() {
  NeuralConfig c;
  c.depth = 4;
  c.cost.kind = CostKind::kVvh;
  c.cost.radius = 1e-3;
  c.count_gradient = CountGradient::kMarginal;
  c.encoder.context = true;
  return c;
}

struct Fixture {
  cases::State s = cases::make_state(bench_config(), 1, 2048, 1);
  ops::Device dev{cl::Context::shared(), false};
  cases::DeviceState ds = cases::upload_state(dev, s);
};
Fixture& fixture() {
  static Fixture f;
  return f;
}

// A device level holding the state's level k (and its child level).
struct DeviceLevels {
  ops::DeviceLevel L, C;
  DeviceLevels(Fixture& f, const ref::Level& l, const ref::Level& c, bool inner, bool child_inner) {
    f.dev.alloc_level(L, l.batch, l.nodes, l.list_per_cloud, inner);
    f.dev.alloc_level(C, c.batch, c.nodes, c.list_per_cloud, child_inner);
    f.dev.upload(l, L);
    f.dev.upload(c, C);
  }
};

// The tree ops, in the order of a forward and a backward (the cases' names).
constexpr const char* kTreeOps[] = {"node_tight_bounds",       "split_forward",      "propagate_forward",
                                    "bound_penalty_forward",   "leaf_cost_forward",  "tree_cost_forward",
                                    "tree_cost_backward",      "leaf_cost_backward", "leaf_marginal_backward",
                                    "point_marginal_backward", "split_backward"};

void register_tree_ops() {
  const std::vector<cases::OpCase> all = cases::tree_op_cases(bench_config());
  for (const char* op : kTreeOps) {
    auto it = std::find_if(all.begin(), all.end(), [op](const cases::OpCase& c) { return c.op == op; });
    if (it == all.end()) throw std::logic_error(std::string("nkd_bench_ops: no case for ") + op);
    const cases::OpCase& c = *it;
    benchmark::RegisterBenchmark(("op/" + c.op + "/device").c_str(),
                                 [c](benchmark::State& st) {
                                   Fixture& f = fixture();
                                   ref::Level L, C;
                                   cases::prepare(c, f.s, L, C);
                                   const int d = f.s.cfg.depth;
                                   DeviceLevels lv(f, L, C, c.level < d, c.level + 1 < d);
                                   c.device(f.dev, f.s, f.ds, lv.L,
                                            lv.C);  // warm-up: the first launch of a size compiles it
                                   f.dev.finish();
                                   for (auto _ : st) {
                                     c.device(f.dev, f.s, f.ds, lv.L, lv.C);
                                     f.dev.finish();
                                   }
                                 })
        ->Unit(benchmark::kMicrosecond)
        ->UseRealTime();
    benchmark::RegisterBenchmark(("op/" + c.op + "/reference").c_str(),
                                 [c](benchmark::State& st) {
                                   Fixture& f = fixture();
                                   ref::Host host;
                                   ref::Level L, C;
                                   cases::prepare(c, f.s, L, C);
                                   for (auto _ : st) {
                                     c.host(host, f.s, L, C);
                                     benchmark::ClobberMemory();
                                   }
                                 })
        ->Unit(benchmark::kMicrosecond)
        ->UseRealTime();
  }
}

// The encoder on level 2 (36 nodes, 108 rows), forward and backward.
void BM_EncoderForwardDevice(benchmark::State& st) {
  Fixture& f = fixture();
  DeviceLevels lv(f, f.s.lv[2], f.s.lv[3], true, true);
  ops::encoder_forward(f.dev, f.s.cfg.encoder, f.ds.params[2], f.ds.pts, lv.L);  // warm-up
  f.dev.finish();
  for (auto _ : st) {
    ops::encoder_forward(f.dev, f.s.cfg.encoder, f.ds.params[2], f.ds.pts, lv.L);
    f.dev.finish();
  }
}
void BM_EncoderForwardReference(benchmark::State& st) {
  Fixture& f = fixture();
  ref::Host host;
  ref::Level L = f.s.lv[2];
  for (auto _ : st) ref::encoder_forward(host, f.s.cfg.encoder, f.s.params[2], f.s.pts, L);
}
void BM_EncoderBackwardDevice(benchmark::State& st) {
  Fixture& f = fixture();
  DeviceLevels lv(f, f.s.lv[2], f.s.lv[3], true, true);
  ops::encoder_forward(f.dev, f.s.cfg.encoder, f.ds.params[2], f.ds.pts, lv.L);
  ops::DeviceParams g = cases::device_params(f.dev, f.s.cfg.encoder, f.s.grads[2]);
  ops::encoder_backward(f.dev, f.s.cfg.encoder, f.ds.params[2], lv.L, g);  // warm-up
  for (auto _ : st) {
    ops::encoder_backward(f.dev, f.s.cfg.encoder, f.ds.params[2], lv.L, g);
    f.dev.finish();
  }
}
void BM_EncoderBackwardReference(benchmark::State& st) {
  Fixture& f = fixture();
  ref::Host host;
  ref::Level L = f.s.lv[2];
  ref::encoder_forward(host, f.s.cfg.encoder, f.s.params[2], f.s.pts, L);  // the activations
  std::vector<double> g = f.s.grads[2];
  for (auto _ : st) ref::encoder_backward(host, f.s.cfg.encoder, f.s.params[2], L, g);
}
BENCHMARK(BM_EncoderForwardDevice)->Name("op/encoder_forward/device")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_EncoderForwardReference)->Name("op/encoder_forward/reference")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EncoderBackwardDevice)->Name("op/encoder_backward/device")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_EncoderBackwardReference)->Name("op/encoder_backward/reference")->Unit(benchmark::kMicrosecond);

// One dense layer 32 -> 32 with ReLU over the rows of level 4 (1296 nodes x 3 axes).
constexpr size_t kDenseRows = 3888;
EncoderLayer dense_layer() {
  EncoderLayer l;
  l.in = l.out = 32;
  return l;
}
void BM_DenseDevice(benchmark::State& st) {
  Fixture& f = fixture();
  const EncoderLayer l = dense_layer();
  cl::Buffer x = f.dev.reals(kDenseRows * 32), w = f.dev.reals(32 * 32), b = f.dev.reals(32),
             y = f.dev.reals(kDenseRows * 32), gy = f.dev.reals(kDenseRows * 32), gw = f.dev.reals(32 * 32),
             gb = f.dev.reals(32), gx;
  for (const cl::Buffer* buf : {&x, &w, &b, &gy, &gw, &gb})
    f.dev.put(*buf, std::vector<double>(buf->bytes() / 4, 0.25));
  auto run = [&] {
    if (st.range(0) == 0)
      ops::dense_forward(f.dev, l, kDenseRows, x, w, b, y);
    else
      ops::dense_backward(f.dev, l, kDenseRows, x, y, gy, w, gw, gb, &gx);
    f.dev.finish();
  };
  run();  // warm-up
  for (auto _ : st) run();
}
void BM_DenseReference(benchmark::State& st) {
  const EncoderLayer l = dense_layer();
  ref::Host host;
  std::vector<double> x(kDenseRows * 32, 0.25), w(32 * 32, 0.25), b(32, 0.25), y, gy(kDenseRows * 32, 0.25),
      gw(32 * 32), gb(32), gx;
  ref::dense_forward(host, l, kDenseRows, x, w, b, y);
  for (auto _ : st) {
    if (st.range(0) == 0)
      ref::dense_forward(host, l, kDenseRows, x, w, b, y);
    else
      ref::dense_backward(host, l, kDenseRows, x, y, gy, w, gw, gb, &gx);
  }
}
BENCHMARK(BM_DenseDevice)->Name("op/dense_forward/device")->Arg(0)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_DenseReference)->Name("op/dense_forward/reference")->Arg(0)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DenseDevice)->Name("op/dense_backward/device")->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_DenseReference)->Name("op/dense_backward/reference")->Arg(1)->Unit(benchmark::kMicrosecond);

// Adam over one shipped-size encoder's parameters (the default compact encoder with context).
void BM_AdamStepDevice(benchmark::State& st) {
  Fixture& f = fixture();
  const size_t n = f.s.cfg.encoder.parameter_count();
  cl::Buffer p = f.dev.reals(n), g = f.dev.reals(n), m = f.dev.reals(n), v = f.dev.reals(n);
  for (const cl::Buffer* buf : {&p, &g, &m, &v}) f.dev.zero(*buf);
  int t = 0;
  ops::adam_step(f.dev, AdamStep{1e-3, ++t}, p, g, m, v);  // warm-up
  f.dev.finish();
  for (auto _ : st) {
    ops::adam_step(f.dev, AdamStep{1e-3, ++t}, p, g, m, v);
    f.dev.finish();
  }
}
void BM_AdamStepReference(benchmark::State& st) {
  const size_t n = bench_config().encoder.parameter_count();
  ref::Host host;
  std::vector<double> p(n, 0.1), g(n, 0.01), m(n), v(n);
  int t = 0;
  for (auto _ : st) ref::adam_step(host, AdamStep{1e-3, ++t}, p, g, m, v);
}
BENCHMARK(BM_AdamStepDevice)->Name("op/adam_step/device")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_AdamStepReference)->Name("op/adam_step/reference")->Unit(benchmark::kMicrosecond);

}  // namespace

int main(int argc, char** argv) {
  register_tree_ops();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
