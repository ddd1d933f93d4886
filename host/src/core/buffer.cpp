// SPDX-License-Identifier: MIT
#include "nkd/core/buffer.h"

#include <cstdint>
#include <cstdlib>
#include <new>
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace nkd {
namespace {
constexpr size_t kHuge = size_t(1) << 21;  // the x86-64 and arm64 transparent huge page
}

void* raw_allocate(size_t bytes) {
  if (bytes == 0) bytes = 1;
  const size_t align = bytes >= kHuge ? kHuge : 64;
  const size_t size = (bytes + align - 1) / align * align;  // aligned_alloc wants a multiple
  void* p = std::aligned_alloc(align, size);
  if (!p) throw std::bad_alloc();
  if (align == kHuge) advise_huge_pages(p, size);  // advice only: a refusal changes nothing
  return p;
}

void raw_free(void* p) { std::free(p); }

void advise_huge_pages(void* p, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  const uintptr_t b = (reinterpret_cast<uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t e = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(kHuge - 1);
  if (p && e > b) madvise(reinterpret_cast<void*>(b), e - b, MADV_HUGEPAGE);
#else
  (void)p, (void)bytes;
#endif
}

}  // namespace nkd
