// Counts heap allocations of this process while an AllocationCounter is alive (style.md item 6:
// a test fails if Solve allocates).
//
// Two counters, because Eigen allocates with malloc and the standard library with operator new:
//  - operator new: replaced for the whole test binary (every form, with the matching deletes).
//  - malloc: in a plain build, malloc, calloc and realloc are interposed (glibc's __libc_*
//    functions do the work); under AddressSanitizer, which owns malloc, its allocation hook
//    counts instead.
#pragma once

#include <cstdint>

namespace dynfly::testing {

class AllocationCounter {
 public:
  AllocationCounter();
  ~AllocationCounter();
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;

  std::int64_t news() const;     // operator new calls since construction
  std::int64_t mallocs() const;  // malloc-level allocations since construction (new included)
};

}  // namespace dynfly::testing
