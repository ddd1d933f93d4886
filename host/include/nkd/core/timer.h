// SPDX-License-Identifier: MIT
// Wall-clock timer in milliseconds.
#pragma once
#include <chrono>

namespace nkd {
class Timer {
 public:
  Timer() : t0_(std::chrono::steady_clock::now()) {}
  double ms() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0_).count();
  }
  void reset() { t0_ = std::chrono::steady_clock::now(); }

 private:
  std::chrono::steady_clock::time_point t0_;
};
}  // namespace nkd
