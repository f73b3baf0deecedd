// Counts heap allocations for the whole test binary: the global operator new/delete are
// replaced, and (outside AddressSanitizer builds, whose runtime owns malloc) so are malloc,
// calloc and realloc, which is where Eigen's dynamic matrices allocate.
#include "alloc_counter.h"

#include <cstdlib>
#include <new>

namespace {
std::atomic<long> g_count{0};
}

namespace maglev::test {
long allocations() { return g_count.load(); }
}  // namespace maglev::test

#if !defined(__SANITIZE_ADDRESS__)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* malloc(std::size_t n) {
  ++g_count;
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) {
  ++g_count;
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) {
  ++g_count;
  return __libc_realloc(p, n);
}
}
#endif

void* operator new(std::size_t n) {
  ++g_count;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  ++g_count;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
