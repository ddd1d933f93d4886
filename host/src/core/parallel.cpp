// SPDX-License-Identifier: MIT
#include "nkd/core/parallel.h"

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <exception>
#include <thread>
#include <vector>

namespace nkd {
namespace {
std::atomic<int> g_override{0};
// ScopedThreads: the calling thread's own count, handed on to the threads its loops start.
thread_local int t_override = 0;
std::atomic<int> g_busy{0};  // extra threads currently running fork_join branches

// Read once: hardware_concurrency() opens /sys files on every call, and parallel loops ask often.
int default_thread_count() {
  if (const char* env = std::getenv("NKD_THREADS")) {
    int n = std::atoi(env);
    if (n > 0) return n;
  }
  return int(std::max(1u, std::thread::hardware_concurrency()));
}
}  // namespace

int thread_count() {
  if (t_override) return t_override;
  if (int o = g_override.load()) return o;
  static const int n = default_thread_count();
  return n;
}

void set_thread_count(int n) { g_override = std::max(0, n); }

ScopedThreads::ScopedThreads(int n) : previous_(t_override) {
  if (n > 0) t_override = n;
}
ScopedThreads::~ScopedThreads() { t_override = previous_; }

void parallel_for(size_t n, size_t grain, const std::function<void(size_t, size_t)>& body) {
  if (n == 0) return;
  size_t threads = size_t(thread_count());
  size_t chunks = std::min(threads, std::max<size_t>(1, n / std::max<size_t>(1, grain)));
  if (chunks <= 1) {
    body(0, n);
    return;
  }
  std::vector<std::thread> pool;
  std::vector<std::exception_ptr> errors(chunks);
  for (size_t c = 0; c < chunks; ++c) {
    size_t b = n * c / chunks, e = n * (c + 1) / chunks;
    auto run = [&, b, e, c, inherit = t_override] {
      t_override = inherit;
      try {
        body(b, e);
      } catch (...) {
        errors[c] = std::current_exception();
      }
    };
    if (c + 1 == chunks)
      run();
    else
      pool.emplace_back(run);
  }
  for (auto& t : pool) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

void parallel_for_dynamic(size_t n, size_t grain, const std::function<void(size_t, size_t)>& body, int threads) {
  if (n == 0) return;
  grain = std::max<size_t>(1, grain);
  size_t chunks = (n + grain - 1) / grain;
  size_t workers = std::min(chunks, size_t(threads > 0 ? threads : thread_count()));
  if (workers <= 1) {
    body(0, n);
    return;
  }
  std::atomic<size_t> next{0};
  std::vector<std::exception_ptr> errors(workers);
  const int inherit = t_override;
  auto work = [&](size_t w) {
    t_override = inherit;
    try {
      for (size_t c; (c = next.fetch_add(1)) < chunks;) body(c * grain, std::min(n, (c + 1) * grain));
    } catch (...) {
      errors[w] = std::current_exception();
      next = chunks;  // stop the others early
    }
  };
  std::vector<std::thread> pool;
  for (size_t w = 1; w < workers; ++w) pool.emplace_back(work, w);
  work(0);
  for (auto& t : pool) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

void fork_join(bool fork, const std::function<void()>& a, const std::function<void()>& b) {
  // Take a thread slot only if one is free; otherwise run both inline (same result either way).
  // Whichever branch finishes first gives the slot back at once, so the other branch's subtrees
  // can fork while it waits (the join no longer idles a slot).
  if (fork && g_busy.fetch_add(1) + 1 < thread_count()) {
    std::atomic<bool> one_done{false};
    auto finish_one = [&] {
      if (!one_done.exchange(true)) g_busy.fetch_sub(1);
    };
    std::exception_ptr err;
    std::thread t([&, inherit = t_override] {
      t_override = inherit;
      try {
        b();
      } catch (...) {
        err = std::current_exception();
      }
      finish_one();
    });
    try {
      a();
    } catch (...) {
      finish_one();
      t.join();
      throw;
    }
    finish_one();
    t.join();
    if (err) std::rethrow_exception(err);
    return;
  }
  if (fork) g_busy.fetch_sub(1);
  a();
  b();
}

}  // namespace nkd
