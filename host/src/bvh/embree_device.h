// SPDX-License-Identifier: MIT
// One Embree device per process (internal to the bvh module) and its error check.
#pragma once
#include <embree3/rtcore.h>

#include <limits>

#include "nkd/bvh/build_embree.h"
#include "nkd/bvh/traverse.h"
#include "nkd/geometry/mesh.h"

namespace nkd {

/// The process's Embree device, created on first use (thread-safe); NKD_EMBREE_CONFIG, if set,
/// is passed to rtcNewDevice (e.g. "threads=1").
RTCDevice embree_device();

/// Throws nkd::Error naming `what` and Embree's error code if the device reports one.
void embree_check(const char* what);

/// An Embree ray (and an empty hit) for `ray` over [tnear, tfar]: every field Embree reads set.
inline RTCRayHit embree_ray(const Ray& ray, float tnear, float tfar) {
  RTCRayHit rh;
  rh.ray.org_x = ray.org.x, rh.ray.org_y = ray.org.y, rh.ray.org_z = ray.org.z;
  rh.ray.dir_x = ray.dir.x, rh.ray.dir_y = ray.dir.y, rh.ray.dir_z = ray.dir.z;
  rh.ray.tnear = tnear;
  rh.ray.tfar = tfar;
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xffffffffu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  return rh;
}

/// Embree's build quality for ours.
inline RTCBuildQuality embree_quality(BvhQuality q) {
  return q == BvhQuality::kHigh ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM;
}

/// A committed Embree scene of one triangle geometry at `quality` (Embree's own builder): the
/// mesh's triangles ids[0..count), or 0..count when `ids` is null. Vertices: `shared`, the mesh's
/// positions as packed floats with one float of padding (Embree's 16-byte loads), used in place
/// and outliving the scene; or, when null, copied into Embree's own buffer.
RTCScene embree_triangle_scene(const Mesh& mesh, const uint32_t* ids, size_t count, const float* shared,
                               BvhQuality quality);

/// The closest hit of `ray` in `scene` (rtcIntersect1 over [tnear, tfar]): `tri` is Embree's
/// primID; `inst`, where given, receives instID[0].
inline Hit embree_intersect(RTCScene scene, const Ray& ray, uint32_t* inst = nullptr) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh = embree_ray(ray, ray.tnear, ray.tfar);
  rtcIntersect1(scene, &ctx, &rh);
  Hit h;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return h;
  h.t = rh.ray.tfar;
  h.tri = rh.hit.primID;
  h.u = rh.hit.u, h.v = rh.hit.v;
  if (inst) *inst = rh.hit.instID[0];
  return h;
}

/// Whether anything in `scene` blocks `ray` over [tnear, tfar] (rtcOccluded1).
inline bool embree_occluded(RTCScene scene, const Ray& ray) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay r = embree_ray(ray, ray.tnear, ray.tfar).ray;
  rtcOccluded1(scene, &ctx, &r);
  return r.tfar == -std::numeric_limits<float>::infinity();
}

}  // namespace nkd
