// SPDX-License-Identifier: MIT
#include "nkd/render/path_tracer.h"

#include <algorithm>
#include <cmath>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/rng.h"
#include "nkd/core/timer.h"
#include "nkd/io/file.h"

#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb_image_write.h>

namespace nkd {
namespace {

constexpr float kPi = 3.14159265358979f;

Vec3 sky(const Vec3& dir) {
  float s = 0.5f * (dir.y + 1.0f);
  return (1.0f - s) * Vec3(1.0f, 1.0f, 1.0f) + s * Vec3(0.45f, 0.65f, 1.0f);
}

// Orthonormal basis around n (Duff et al. 2017).
void basis(const Vec3& n, Vec3& b1, Vec3& b2) {
  float sign = std::copysign(1.0f, n.z);
  float a = -1.0f / (sign + n.z);
  float b = n.x * n.y * a;
  b1 = Vec3(1.0f + sign * n.x * n.x * a, sign * b, -sign * n.x);
  b2 = Vec3(b, sign + n.y * n.y * a, -n.y);
}

Vec3 cosine_direction(const Vec3& n, Rng& rng) {
  float u1 = float(rng.uniform()), u2 = float(rng.uniform());
  float r = std::sqrt(u1), phi = 2.0f * kPi * u2;
  Vec3 b1, b2;
  basis(n, b1, b2);
  return glm::normalize(r * std::cos(phi) * b1 + r * std::sin(phi) * b2 + std::sqrt(std::max(0.0f, 1.0f - u1)) * n);
}

Rng path_rng(uint64_t seed, uint64_t path) {
  return Rng(seed * 0x9E3779B97F4A7C15ull ^ (path + 1) * 0xD1B54A32D192ED03ull);
}

Camera look_from(const std::string& name, const Vec3& eye, const Vec3& target, float yfov) {
  Camera c;
  c.name = name;
  c.eye = eye;
  c.forward = glm::normalize(target - eye);
  c.up = Vec3(0.0f, 1.0f, 0.0f);
  c.yfov = yfov;
  return c;
}

struct Frame {
  Vec3 eye, forward, right, up;
  float tan_half;
  explicit Frame(const Camera& c) : eye(c.eye), forward(glm::normalize(c.forward)), tan_half(std::tan(0.5f * c.yfov)) {
    Vec3 r = glm::cross(forward, c.up);
    if (glm::length(r) < 1e-6f) r = glm::cross(forward, std::fabs(forward.x) < 0.9f ? Vec3(1, 0, 0) : Vec3(0, 0, 1));
    right = glm::normalize(r);
    up = glm::cross(right, forward);
  }
};

void check_options(int width, int height, int ppp) {
  if (width <= 0 || height <= 0 || ppp <= 0 || size_t(width) * size_t(height) * size_t(ppp) > (size_t(1) << 31))
    throw InvalidArgument("render: width, height and paths per pixel must be positive (and their product < 2^31)");
}

}  // namespace

std::vector<Camera> scene_views(const Scene& scene) {
  std::vector<Camera> views;
  for (const SceneCamera& c : scene.cameras) views.push_back({c.name, c.eye, c.forward, c.up, c.yfov});
  if (!views.empty()) return views;
  Bounds b = scene.mesh.bounds();
  Vec3 centre = 0.5f * (b.lo + b.hi);
  float radius = std::max(1e-6f, 0.5f * glm::length(b.hi - b.lo));
  const float yfov = 0.7f;  // about 40 degrees
  Vec3 from = glm::normalize(Vec3(0.55f, 0.45f, 0.70f));
  views.push_back(look_from("outside", centre + from * (radius / std::sin(0.5f * yfov)), centre, yfov));
  Vec3 e = b.extent();
  Vec3 along = e.x >= e.z ? Vec3(1, 0, 0) : Vec3(0, 0, 1);
  views.push_back(look_from("inside", centre, centre + along, 1.2f));
  return views;
}

size_t RenderResult::rays() const {
  size_t n = 0;
  for (const RayWave& w : waves) n += w.rays;
  return n;
}

double RenderResult::ms_rays() const {
  double ms = 0;
  for (const RayWave& w : waves) ms += w.ms;
  return ms;
}

std::vector<Ray> primary_rays(const Camera& camera, int width, int height, int ppp, uint64_t seed) {
  check_options(width, height, ppp);
  Frame f(camera);
  float aspect = float(width) / float(height);
  size_t n = size_t(width) * size_t(height) * size_t(ppp);
  std::vector<Ray> rays(n);
  parallel_for(n, 1 << 12, [&](size_t b, size_t e) {
    for (size_t p = b; p < e; ++p) {
      size_t pixel = p / size_t(ppp);
      int x = int(pixel % size_t(width)), y = int(pixel / size_t(width));
      Rng rng = path_rng(seed, p);
      float sx = (2.0f * (float(x) + float(rng.uniform())) / float(width) - 1.0f) * f.tan_half * aspect;
      float sy = (1.0f - 2.0f * (float(y) + float(rng.uniform())) / float(height)) * f.tan_half;
      rays[p].org = f.eye;
      rays[p].dir = glm::normalize(f.forward + sx * f.right + sy * f.up);
      rays[p].tnear = 0.0f;
    }
  });
  return rays;
}

RenderResult render(const Mesh& mesh, const Camera& camera, const RenderOptions& o, const TraceBatch& trace) {
  check_options(o.width, o.height, o.paths_per_pixel);
  if (o.bounces < 0) throw InvalidArgument("render: bounces must be >= 0");
  Timer total;
  RenderResult res;
  res.width = o.width;
  res.height = o.height;
  size_t n = size_t(o.width) * size_t(o.height) * size_t(o.paths_per_pixel);
  Bounds sb = mesh.bounds();
  const float eps = 2e-5f * std::max(1e-6f, glm::length(sb.hi - sb.lo));  // hit-point offset

  std::vector<Vec3> radiance(n, Vec3(0.0f)), throughput(n, Vec3(1.0f));
  std::vector<uint32_t> path_of(n);
  for (size_t p = 0; p < n; ++p) path_of[p] = uint32_t(p);
  std::vector<Ray> rays = primary_rays(camera, o.width, o.height, o.paths_per_pixel, o.seed);
  std::vector<Hit> hits;
  for (int bounce = 0; !rays.empty(); ++bounce) {
    RayWave wave;
    wave.bounce = bounce;
    wave.rays = rays.size();
    Timer t;
    trace(rays, hits);
    wave.ms = t.ms();
    if (o.keep_rays) wave.kept = rays;
    res.waves.push_back(std::move(wave));
    // Shade: escaped paths collect the sky; the others continue (or end after the last bounce).
    std::vector<uint8_t> cont(rays.size(), 0);
    std::vector<Ray> next(rays.size());
    parallel_for(rays.size(), 1 << 12, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) {
        uint32_t p = path_of[i];
        if (!hits[i].hit()) {
          radiance[p] += throughput[p] * sky(rays[i].dir);
          continue;
        }
        if (bounce >= o.bounces) continue;
        const uint32_t tri = hits[i].tri;
        Vec3 v0 = mesh.vertex(tri, 0), v1 = mesh.vertex(tri, 1), v2 = mesh.vertex(tri, 2);
        Vec3 ng = glm::normalize(glm::cross(v1 - v0, v2 - v0));
        if (glm::dot(ng, rays[i].dir) > 0.0f) ng = -ng;
        Vec3 pos = rays[i].org + hits[i].t * rays[i].dir;
        Rng rng = path_rng(o.seed, uint64_t(p) + uint64_t(bounce + 1) * n);
        next[i].org = pos + eps * ng;
        next[i].dir = cosine_direction(ng, rng);
        next[i].tnear = 0.0f;
        throughput[p] *= o.albedo;  // cosine-weighted sampling: the cosine / pdf factor is pi
        cont[i] = 1;
      }
    });
    std::vector<Ray> compact;
    std::vector<uint32_t> compact_path;
    for (size_t i = 0; i < rays.size(); ++i)
      if (cont[i]) {
        compact.push_back(next[i]);
        compact_path.push_back(path_of[i]);
      }
    rays.swap(compact);
    path_of.swap(compact_path);
  }
  res.rgb.assign(size_t(o.width) * size_t(o.height) * 3, 0.0f);
  for (size_t pixel = 0; pixel < size_t(o.width) * size_t(o.height); ++pixel) {
    Vec3 sum(0.0f);
    for (int s = 0; s < o.paths_per_pixel; ++s) sum += radiance[pixel * size_t(o.paths_per_pixel) + size_t(s)];
    sum /= float(o.paths_per_pixel);
    for (int c = 0; c < 3; ++c) res.rgb[3 * pixel + size_t(c)] = sum[c];
  }
  res.ms_total = total.ms();
  return res;
}

void write_png(const std::string& path, const RenderResult& r) {
  std::vector<unsigned char> px(r.rgb.size());
  for (size_t i = 0; i < px.size(); ++i) {
    float v = std::pow(std::clamp(r.rgb[i], 0.0f, 1.0f), 1.0f / 2.2f);
    px[i] = (unsigned char)std::lround(v * 255.0f);
  }
  // Encoded in memory, then written atomically (a failed write is an error, never a torn file).
  std::string bytes;
  auto append = [](void* ctx, void* data, int size) {
    static_cast<std::string*>(ctx)->append(static_cast<char*>(data), size_t(size));
  };
  if (!stbi_write_png_to_func(append, &bytes, r.width, r.height, 3, px.data(), r.width * 3))
    throw InputError(path, "cannot encode PNG");
  write_file_atomic(path, bytes);
}

}  // namespace nkd
