// SPDX-License-Identifier: MIT
// A wavefront path tracer over any ray-casting backend (our BVHs or Embree): primary rays, then
// `bounces` diffuse bounces (cosine-weighted, grey Lambertian surfaces, a sky dome as the only
// light). Each wave of rays is traced as one batch and timed, so ray times per bounce are recorded
// the way the paper reports them. Deterministic: every path has its own random stream, and
// pixels are summed in a fixed order, so the image does not depend on threads; two backends that
// return the same hits render the same image bit for bit.
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "nkd/bvh/traverse.h"
#include "nkd/io/gltf.h"

namespace nkd {

struct Camera {
  std::string name;
  Vec3 eye{0.0f}, forward{0.0f, 0.0f, -1.0f}, up{0.0f, 1.0f, 0.0f};
  float yfov = 0.8f;  ///< radians
};

/// The scene's glTF cameras when it has any; otherwise automatic views that see the geometry:
/// "outside" (from above and beside the box, its bounding sphere filling the frame) and "inside"
/// (from the box centre along its longest horizontal axis: interiors and levels).
std::vector<Camera> scene_views(const Scene& scene);

struct RenderOptions {
  int width = 320, height = 180;  ///< sized for 2 cores; the paper renders 3840x2160
  int paths_per_pixel = 2;        ///< the paper uses 5
  int bounces = 4;                ///< diffuse bounces after the primary hit
  uint64_t seed = 1;
  float albedo = 0.7f;
  bool keep_rays = false;  ///< keep every wave's rays in the result (benchmarks)
};

/// One wave: the rays of one bounce (0 = primary), traced as one batch.
struct RayWave {
  int bounce = 0;
  size_t rays = 0;
  double ms = 0;
  std::vector<Ray> kept;  ///< with keep_rays
};

struct RenderResult {
  int width = 0, height = 0;
  std::vector<float> rgb;  ///< [height][width][3], linear radiance
  std::vector<RayWave> waves;
  double ms_total = 0;
  size_t rays() const;
  double ms_rays() const;  ///< time spent tracing, summed over waves
};

/// Traces a batch: hits[i] for rays[i] (closest hit).
using TraceBatch = std::function<void(const std::vector<Ray>& rays, std::vector<Hit>& hits)>;

/// Renders `mesh` from `camera`; InvalidArgument for a non-positive size or path count.
RenderResult render(const Mesh& mesh, const Camera& camera, const RenderOptions& o, const TraceBatch& trace);

/// The primary rays of `render` (one per path, pixel-major), for benchmarks and tests.
std::vector<Ray> primary_rays(const Camera& camera, int width, int height, int paths_per_pixel, uint64_t seed);

/// 8-bit sRGB PNG of a render (clamped, gamma 2.2); Error naming the path if it cannot be written.
void write_png(const std::string& path, const RenderResult& r);

}  // namespace nkd
