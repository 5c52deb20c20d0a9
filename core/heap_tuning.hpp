#pragma once
// glibc hands blocks above its mmap threshold back to the kernel when they are freed,
// and trims the heap's free top, so a solver that allocates its temporaries per step
// (Tpetra vectors, Kokkos views, the output's buffers) page-faults and zeroes fresh
// pages again each time: at 64 particles per cell (stiff_impulse, k = 50, one frame)
// 13 % of the run went to those page faults and their memset.
#include <climits>
#include <malloc.h>

namespace ipg {

// Call at the start of main(): blocks up to 32 MB (glibc's largest mmap threshold) come from
// the heap, and the heap is not trimmed, so freed memory is reused without faults.
inline void keep_freed_heap_memory() {
  mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);
  mallopt(M_TRIM_THRESHOLD, INT_MAX);
}

} // namespace ipg
