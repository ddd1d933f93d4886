// SPDX-License-Identifier: MIT
// Minimal fork-join helpers. Results never depend on the thread count: work is split into
// fixed chunks and every output slot is written by exactly one task.
#pragma once
#include <cstddef>
#include <functional>

namespace nkd {

/// Threads used by parallel loops: NKD_THREADS if set, else the hardware concurrency.
int thread_count();
/// Overrides thread_count() (0 restores the default).
void set_thread_count(int n);

/// Sets thread_count() for the loops the calling thread starts (and the threads they start) while
/// it lives, leaving other callers' count alone: a library call's `threads` option. n <= 0: no change.
class ScopedThreads {
 public:
  explicit ScopedThreads(int n);
  ~ScopedThreads();
  ScopedThreads(const ScopedThreads&) = delete;
  ScopedThreads& operator=(const ScopedThreads&) = delete;

 private:
  int previous_;
};

/// Runs body(begin, end) over [0, n) in chunks of at least `grain`, on up to thread_count() threads.
void parallel_for(size_t n, size_t grain, const std::function<void(size_t, size_t)>& body);

/// Like parallel_for, but threads take chunks of `grain` from a shared counter (for work of uneven
/// cost per item: rays, per-leaf builds). `threads` > 0 caps the threads used.
void parallel_for_dynamic(size_t n, size_t grain, const std::function<void(size_t, size_t)>& body, int threads = 0);

/// Runs a and b, b possibly on another thread when `fork` is true and a thread is free.
void fork_join(bool fork, const std::function<void()>& a, const std::function<void()>& b);

}  // namespace nkd
