#include "core/gaussian_math.hpp"

namespace ipg {

void rotate_sh_rest_all(int degree, std::size_t count, const Mat3* rotations, double* f_rest) {
  if (degree < 1 || count == 0) return;
  const std::size_t stride = 3 * static_cast<std::size_t>(sh_rest_count(degree));
  // Host memory (plain arrays, e.g. GaussianModel's vectors), hence the host space.
  Kokkos::parallel_for(
      "ipg::rotate_sh_rest_all", Kokkos::RangePolicy<Kokkos::DefaultHostExecutionSpace>(0, count),
      [=](const std::size_t g) { rotate_sh_rest_rgb(rotations[g], degree, f_rest + g * stride); });
}

} // namespace ipg
