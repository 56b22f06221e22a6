#include "allocation_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

namespace {

std::atomic<int> g_enabled{0};
std::atomic<std::int64_t> g_news{0};
std::atomic<std::int64_t> g_mallocs{0};

void CountNew() {
  if (g_enabled.load(std::memory_order_relaxed) > 0) g_news.fetch_add(1, std::memory_order_relaxed);
}
void CountMalloc() {
  if (g_enabled.load(std::memory_order_relaxed) > 0) g_mallocs.fetch_add(1, std::memory_order_relaxed);
}

void* NewOrThrow(std::size_t size) {
  CountNew();
  void* p = std::malloc(size == 0 ? 1 : size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void* AlignedNewOrThrow(std::size_t size, std::align_val_t align) {
  CountNew();
  const std::size_t a = static_cast<std::size_t>(align);
  void* p = std::aligned_alloc(a, (size + a - 1) / a * a);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}

}  // namespace

void* operator new(std::size_t size) { return NewOrThrow(size); }
void* operator new[](std::size_t size) { return NewOrThrow(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  CountNew();
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  CountNew();
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new(std::size_t size, std::align_val_t align) { return AlignedNewOrThrow(size, align); }
void* operator new[](std::size_t size, std::align_val_t align) { return AlignedNewOrThrow(size, align); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

#if defined(__SANITIZE_ADDRESS__)
extern "C" int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*, std::size_t),
                                                         void (*free_hook)(const volatile void*));
namespace {
void MallocHook(const volatile void*, std::size_t) { CountMalloc(); }
void FreeHook(const volatile void*) {}
[[maybe_unused]] const int g_hooks_installed = __sanitizer_install_malloc_and_free_hooks(MallocHook, FreeHook);
}  // namespace
#else
extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* p, std::size_t size);
void* malloc(std::size_t size) {
  CountMalloc();
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) {
  CountMalloc();
  return __libc_calloc(count, size);
}
void* realloc(void* p, std::size_t size) {
  CountMalloc();
  return __libc_realloc(p, size);
}
}
#endif

namespace dynfly::testing {

AllocationCounter::AllocationCounter() {
  g_news = 0;
  g_mallocs = 0;
  g_enabled.fetch_add(1);
}
AllocationCounter::~AllocationCounter() { g_enabled.fetch_sub(1); }
std::int64_t AllocationCounter::news() const { return g_news.load(); }
std::int64_t AllocationCounter::mallocs() const { return g_mallocs.load(); }

}  // namespace dynfly::testing
