// SPDX-License-Identifier: MIT
// One Embree device per process (internal to the bvh module) and its error check.
#pragma once
#include <embree3/rtcore.h>

#include "nkd/bvh/traverse.h"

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

}  // namespace nkd
