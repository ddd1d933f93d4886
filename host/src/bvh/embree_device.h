// SPDX-License-Identifier: MIT
// One Embree device per process (internal to the bvh module) and its error check.
#pragma once
#include <embree3/rtcore.h>

namespace nkd {

/// The process's Embree device, created on first use (thread-safe); NKD_EMBREE_CONFIG, if set,
/// is passed to rtcNewDevice (e.g. "threads=1").
RTCDevice embree_device();

/// Throws nkd::Error naming `what` and Embree's error code if the device reports one.
void embree_check(const char* what);

}  // namespace nkd
