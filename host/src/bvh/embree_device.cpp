// SPDX-License-Identifier: MIT
#include "embree_device.h"

#include <cstdlib>
#include <string>

#include "nkd/core/error.h"

namespace nkd {
namespace {
const char* error_name(RTCError e) {
  switch (e) {
    case RTC_ERROR_NONE:
      return "none";
    case RTC_ERROR_UNKNOWN:
      return "unknown";
    case RTC_ERROR_INVALID_ARGUMENT:
      return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION:
      return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY:
      return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU:
      return "unsupported CPU";
    case RTC_ERROR_CANCELLED:
      return "cancelled";
  }
  return "?";
}
}  // namespace

RTCDevice embree_device() {
  static RTCDevice device = [] {
    const char* cfg = std::getenv("NKD_EMBREE_CONFIG");
    RTCDevice d = rtcNewDevice(cfg);
    if (!d) throw Error(std::string("embree: rtcNewDevice failed (") + error_name(rtcGetDeviceError(nullptr)) + ")");
    return d;
  }();
  return device;
}

void embree_check(const char* what) {
  RTCError e = rtcGetDeviceError(embree_device());
  if (e != RTC_ERROR_NONE) throw Error(std::string("embree: ") + what + " failed (" + error_name(e) + ")");
}

RTCScene embree_triangle_scene(const Mesh& mesh, const uint32_t* ids, size_t count, const float* shared,
                               BvhQuality quality) {
  RTCDevice device = embree_device();
  const RTCBuildQuality q = embree_quality(quality);
  RTCScene scene = rtcNewScene(device);
  rtcSetSceneBuildQuality(scene, q);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetGeometryBuildQuality(geom, q);
  const size_t nv = mesh.positions.size();
  if (shared) {
    rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, shared, 0, 3 * sizeof(float), nv);
  } else {
    auto* v = static_cast<float*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), nv));
    embree_check("rtcSetNewGeometryBuffer (vertices)");
    for (size_t i = 0; i < nv; ++i)
      for (int a = 0; a < 3; ++a) v[3 * i + a] = mesh.positions[i][a];
  }
  auto* ix = static_cast<uint32_t*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), count));
  embree_check("rtcSetNewGeometryBuffer (indices)");
  for (size_t i = 0; i < count; ++i) {
    const size_t t = ids ? ids[i] : i;
    for (int a = 0; a < 3; ++a) ix[3 * i + a] = mesh.triangles[t][a];
  }
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene);
  return scene;
}

}  // namespace nkd
