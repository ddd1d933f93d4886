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

}  // namespace nkd
