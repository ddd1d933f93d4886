// SPDX-License-Identifier: MIT
// Uninitialised arrays for the builders' and the index's large working sets. A std::vector zero-
// fills what it allocates and its pages come 4 KiB at a time: on the machines measured here a
// fresh 16 MiB buffer cost more in page faults than a level of partitioning did. RawBuffer
// allocates without filling, and from 2 MiB up asks the system for huge pages (Linux
// madvise(MADV_HUGEPAGE), honoured where transparent huge pages are "madvise" or "always").
#pragma once
#include <cstddef>
#include <type_traits>
#include <utility>

namespace nkd {

/// Raw storage of `bytes` (at least 1), 64-byte aligned; huge-page backed from 2 MiB up where the
/// system allows. Throws std::bad_alloc when the memory is not there.
void* raw_allocate(size_t bytes);
void raw_free(void* p);
/// Asks for huge pages over the whole 2 MiB pages inside [p, p + bytes) (advice only; nothing where
/// the range holds none or the system has no such advice).
void advise_huge_pages(void* p, size_t bytes);

/// v.resize(n) for a large, fresh std::vector: its storage reserved first and advised to huge pages
/// before resize zero-fills it, so its first touch costs a fault per 2 MiB instead of per 4 KiB.
template <class V>
void resize_huge(V& v, size_t n) {
  if (v.capacity() < n) {
    v.reserve(n);
    advise_huge_pages(v.data(), v.capacity() * sizeof(*v.data()));
  }
  v.resize(n);
}

/// n elements of a trivially copyable T, not initialised; movable, not copyable.
template <class T>
class RawBuffer {
  static_assert(std::is_trivially_copyable<T>::value, "RawBuffer holds plain data");

 public:
  RawBuffer() = default;
  explicit RawBuffer(size_t n) : p_(n ? static_cast<T*>(raw_allocate(n * sizeof(T))) : nullptr), n_(n) {}
  RawBuffer(RawBuffer&& o) noexcept : p_(std::exchange(o.p_, nullptr)), n_(std::exchange(o.n_, 0)) {}
  RawBuffer& operator=(RawBuffer&& o) noexcept {
    if (this != &o) {
      raw_free(p_);
      p_ = std::exchange(o.p_, nullptr);
      n_ = std::exchange(o.n_, 0);
    }
    return *this;
  }
  RawBuffer(const RawBuffer&) = delete;
  RawBuffer& operator=(const RawBuffer&) = delete;
  ~RawBuffer() { raw_free(p_); }

  T* data() { return p_; }
  const T* data() const { return p_; }
  size_t size() const { return n_; }
  T& operator[](size_t i) { return p_[i]; }
  const T& operator[](size_t i) const { return p_[i]; }

 private:
  T* p_ = nullptr;
  size_t n_ = 0;
};

}  // namespace nkd
