// SPDX-License-Identifier: MIT
// One level of the 6-way expanded tree (paper Fig. 1, §5.1) as the neural ops read and write it,
// for both paths: LevelT<HostArrays> holds std::vectors (the CPU reference, read-backs of the
// device), LevelT<DeviceArrays> (nkd/neural/ops.h) holds OpenCL buffers. The arrays have the same
// names, layouts and meaning in both, so tests compare the two paths field by field in one loop
// (for_each_array). Layouts are batch-major (shape letters: kernels/README.md): [B, N, width] per
// node, [B, S] per list entry, with N nodes and S list entries per cloud.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace nkd {

/// Activations one level's encoder keeps for its backward pass (host path).
struct EncoderCache {
  std::vector<std::vector<double>> point_in;  ///< per per-point layer: its input [total points, in]
  std::vector<size_t> row_first;              ///< paper: first point of each row; size R + 1
  std::vector<std::vector<double>> dense_in;  ///< per dense layer: its input [R, in]
  std::vector<double> y;                      ///< [R] last layer output
};

/// Storage of the host path: plain vectors.
struct HostArrays {
  using Real = std::vector<double>;
  using U32 = std::vector<uint32_t>;
  using U8 = std::vector<uint8_t>;
  using Encoder = EncoderCache;
};

/// A batch of clouds of equal size: xyz [B, M, 3], root space.
template <class A>
struct PointsT {
  size_t batch = 0, count = 0;  ///< B, M
  typename A::Real xyz;
};

template <class A>
struct LevelT {
  size_t batch = 1;           ///< B
  size_t nodes = 0;           ///< N per cloud (6^k on level k of a training forward)
  size_t list_per_cloud = 0;  ///< S: list entries per cloud (3^k M)
  // Every level.
  typename A::Real box;   ///< [B, N, 6] lo xyz, hi xyz, root space
  typename A::U32 count;  ///< [B, N] points in the node
  typename A::U32 first;  ///< [B, N] start of the node's ids in `list`
  typename A::U32 list;   ///< [B, S] point ids, per node contiguous
  typename A::Real cost;  ///< [B, N] C of the node (Eq. 4)
  // Inner levels (k < d): the splits.
  typename A::Real tight;         ///< [B, N, 6] tight bounds of the node's points (0 when empty)
  typename A::Real lambda_local;  ///< [B, N, 3] encoder output, relative to the tight bounds (Eq. 7)
  typename A::Real lambda_in;     ///< [B, N, 3] a given lambda relative to the node box (tests)
  typename A::Real lambda;        ///< [B, N, 3] the split relative to the node box (Eq. 14)
  typename A::Real split;         ///< [B, N, 3] b, root space, clamped into the box
  typename A::U8 clamped;         ///< [B, N, 3] 1: the raw offset left the box (no cost gradient)
  typename A::Real option_cost;   ///< [B, N, 4] leaf, x, y, z (inf where not an option)
  typename A::Real weight;        ///< [B, N, 4] soft-min weights of the options (§5.1)
  /// [B, N, 12] per axis a at 4a: the surface weights wL, wR and dwL/db, dwR/db
  /// (NeuralConfig::surface_radius > 0; zero otherwise)
  typename A::Real surface;
  typename A::Real penalty;       ///< [B, N, 3] the bound penalty's terms (Eqs. 9-10)
  // The backward pass.
  typename A::Real grad_cost, grad_count;  ///< [B, N] dL/dC, dL/dN
  typename A::Real grad_box;               ///< [B, N, 6]
  typename A::Real grad_split;             ///< [B, N, 3] dL/db
  typename A::Real grad_lambda_local;      ///< [B, N, 3] dL/dlambda', penalty included
  typename A::Real marginal;               ///< [B, S] per list entry (CountGradient::kMarginal)
  typename A::Encoder enc;                 ///< the encoder's activations
};

/// How one of a level's arrays is sized: `width` values per node, or one per list entry.
struct ArrayShape {
  const char* name;
  bool per_list_entry;  ///< [B, S] instead of [B, N, width]
  size_t width;
  bool inner;     ///< present on inner levels only
  bool backward;  ///< written by the backward pass
};

/// Calls f(shape, a.array, b.array) for every array of the tree that both paths compute (not the
/// inputs lambda_in, not the penalty's terms, not the encoder's activations), in one order. With
/// a single level, pass it twice.
template <class LA, class LB, class F>
void for_each_array(LA& a, LB& b, F&& f) {
  f(ArrayShape{"box", false, 6, false, false}, a.box, b.box);
  f(ArrayShape{"count", false, 1, false, false}, a.count, b.count);
  f(ArrayShape{"first", false, 1, false, false}, a.first, b.first);
  f(ArrayShape{"list", true, 1, false, false}, a.list, b.list);
  f(ArrayShape{"cost", false, 1, false, false}, a.cost, b.cost);
  f(ArrayShape{"tight", false, 6, false, false}, a.tight, b.tight);
  f(ArrayShape{"lambda_local", false, 3, true, false}, a.lambda_local, b.lambda_local);
  f(ArrayShape{"lambda", false, 3, true, false}, a.lambda, b.lambda);
  f(ArrayShape{"split", false, 3, true, false}, a.split, b.split);
  f(ArrayShape{"clamped", false, 3, true, false}, a.clamped, b.clamped);
  f(ArrayShape{"option_cost", false, 4, true, false}, a.option_cost, b.option_cost);
  f(ArrayShape{"weight", false, 4, true, false}, a.weight, b.weight);
  f(ArrayShape{"surface", false, 12, true, false}, a.surface, b.surface);
  f(ArrayShape{"grad_cost", false, 1, false, true}, a.grad_cost, b.grad_cost);
  f(ArrayShape{"grad_count", false, 1, false, true}, a.grad_count, b.grad_count);
  f(ArrayShape{"grad_box", false, 6, false, true}, a.grad_box, b.grad_box);
  f(ArrayShape{"grad_split", false, 3, true, true}, a.grad_split, b.grad_split);
  f(ArrayShape{"grad_lambda_local", false, 3, true, true}, a.grad_lambda_local, b.grad_lambda_local);
  f(ArrayShape{"marginal", true, 1, false, true}, a.marginal, b.marginal);
}

/// Values of one array of a level with B clouds, N nodes and S list entries per cloud.
inline size_t array_size(const ArrayShape& s, size_t B, size_t N, size_t S) {
  return s.per_list_entry ? B * S : B * N * s.width;
}

/// The host path's level (the reference's, and what NeuralCl::level reads back).
using HostLevel = LevelT<HostArrays>;
using LevelArrays = HostLevel;

}  // namespace nkd
