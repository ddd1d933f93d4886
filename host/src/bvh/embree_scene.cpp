// SPDX-License-Identifier: MIT
#include "nkd/bvh/embree_scene.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>

#include "embree_device.h"
#include "nkd/core/error.h"
#include "nkd/core/timer.h"

namespace nkd {

struct EmbreeScene::Impl {
  RTCScene scene = nullptr;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
  }
};

EmbreeScene::EmbreeScene(const Mesh& mesh, BvhQuality quality) : impl_(new Impl) {
  embree_device();  // start-up outside the timed build, as for our builds
  Timer t;
  impl_->scene = embree_triangle_scene(mesh, nullptr, mesh.triangles.size(), nullptr, quality);
  embree_check("rtcCommitScene");
  build_ms_ = t.ms();
}

EmbreeScene::~EmbreeScene() = default;

Hit EmbreeScene::intersect(const Ray& ray) const { return embree_intersect(impl_->scene, ray); }

bool EmbreeScene::occluded(const Ray& ray) const { return embree_occluded(impl_->scene, ray); }

EmbreeAgreement compare_with_embree(const Mesh& mesh, const EmbreeScene& embree, const std::vector<Ray>& rays,
                                    const std::vector<Hit>& ours) {
  if (ours.size() != rays.size()) throw InvalidArgument("compare_with_embree: one hit per ray expected");
  EmbreeAgreement a;
  a.rays = rays.size();
  for (size_t i = 0; i < rays.size(); ++i) {
    Hit e = embree.intersect(rays[i]);
    const Hit& o = ours[i];
    a.hits += o.hit();
    if (e.hit() != o.hit()) {
      ++a.hit_miss;
      continue;
    }
    if (!e.hit()) continue;
    // Beyond 1e-4 relative, and beyond what float origins resolve at all (4 ulp of the largest
    // origin coordinate over the direction's length): very short rays off a surface are otherwise
    // counted for rounding that neither side can avoid (far_strict counts them too).
    float dt = std::fabs(e.t - o.t);
    if (dt > 1e-4f * std::fabs(e.t)) {
      ++a.far_strict;
      float omax = std::max(std::fabs(rays[i].org.x), std::max(std::fabs(rays[i].org.y), std::fabs(rays[i].org.z)));
      float resolution = 4.0f * std::nextafter(omax, INFINITY) - 4.0f * omax;
      if (dt > resolution / std::max(glm::length(rays[i].dir), 1e-30f)) ++a.far;
    }
    if (e.tri != o.tri) {
      Hit mine;
      mine.t = rays[i].tfar;
      intersect_triangle(pack_triangle(mesh, e.tri), rays[i].org, rays[i].dir, rays[i].tnear, mine);
      // A tie: both hits at the same point (a ray through a shared edge or vertex, or coplanar
      // faces), or Embree's triangle hit at our distance by our own test.
      bool tie = std::fabs(e.t - o.t) <= 1e-6f * std::fabs(o.t) ||
                 (mine.hit() && std::fabs(mine.t - o.t) <= 1e-6f * std::fabs(o.t));
      ++(tie ? a.ties : a.other_triangle);
    }
  }
  return a;
}

}  // namespace nkd
