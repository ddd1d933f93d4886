// SPDX-License-Identifier: MIT
// Minimal fork-join helpers. Results never depend on the thread count: work is split into
// fixed chunks and every output slot is written by exactly one task.
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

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

/// The scatter of a stable counting sort of items [0, n) (n < 2^32) by key(i) in [0, keys), on the
/// threads over `chunks` fixed chunks: each chunk counts its keys, then scatters from its own
/// offsets (keys ascending, chunks in order within a key), so every key's items keep index order
/// whatever the thread count. place(i, slot) receives each item's slot. Returns each key's first
/// slot (keys + 1 entries, the last n).
template <class Key, class Place>
std::vector<size_t> stable_scatter(size_t n, size_t keys, size_t chunks, Key key, Place place) {
  std::vector<std::vector<uint32_t>> count(chunks, std::vector<uint32_t>(keys, 0));
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c)
      for (size_t i = n * c / chunks, e = n * (c + 1) / chunks; i < e; ++i) ++count[c][key(i)];
  });
  std::vector<size_t> first(keys + 1);
  size_t at = 0;
  for (size_t k = 0; k < keys; ++k) {
    first[k] = at;
    for (size_t c = 0; c < chunks; ++c) {
      const uint32_t m = count[c][k];
      count[c][k] = uint32_t(at);  // the chunk's first slot for key k
      at += m;
    }
  }
  first[keys] = at;
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c)
      for (size_t i = n * c / chunks, e = n * (c + 1) / chunks; i < e; ++i) place(i, size_t(count[c][key(i)]++));
  });
  return first;
}

}  // namespace nkd
