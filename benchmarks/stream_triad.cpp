// The machine's memory bandwidth as the kernels see it: STREAM's triad a = b + s c over
// arrays far larger than the caches, as a Kokkos kernel on the threads Kokkos was
// given. Prints one CSV row: threads,elements,best_seconds,triad_gb_per_s (STREAM's
// convention: 24 bytes per element, write-allocate traffic not counted).
//   stream_triad [ELEMENTS] [--kokkos-threads=T]
#include "core/thread_placement.hpp"
#include "core/types.hpp"
#include <chrono>
#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  ipg::apply_default_thread_placement(argv);
  Kokkos::ScopeGuard kokkos(argc, argv);
  const long long elements = argc > 1 && argv[1][0] != '-' ? std::atoll(argv[1]) : (1LL << 25);
  if (elements <= 0) {
    std::fprintf(stderr, "error: ELEMENTS must be positive\n");
    return 1;
  }
  using Range = Kokkos::RangePolicy<ipg::ExecSpace, Kokkos::IndexType<long long>>;
  ipg::DeviceView<double*> a("a", elements), b("b", elements), c("c", elements);
  Kokkos::deep_copy(b, 1.0);
  Kokkos::deep_copy(c, 2.0);
  const double s = 3.0;
  double best = 1e300;
  for (int repeat = 0; repeat < 10; ++repeat) {
    Kokkos::fence();
    const auto start = std::chrono::steady_clock::now();
    Kokkos::parallel_for(
        "stream_triad", Range(0, elements), KOKKOS_LAMBDA(const long long i) { a(i) = b(i) + s * c(i); });
    Kokkos::fence();
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    best = seconds < best ? seconds : best;
  }
  auto check = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Kokkos::subview(a, elements - 1));
  if (check() != 7.0) {
    std::fprintf(stderr, "error: triad result %g, expected 7\n", check());
    return 1;
  }
  std::printf("%d,%lld,%.6e,%.3f\n", ipg::ExecSpace::concurrency(), elements, best, 24.0 * elements / best / 1e9);
  return 0;
}
