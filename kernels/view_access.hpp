#pragma once
// Reading and writing rows of particle/grid Views as small vectors and matrices.
#include "core/math3.hpp"
#include "core/types.hpp"

namespace ipg {

KOKKOS_FORCEINLINE_FUNCTION Vec3 row3(const DeviceView<double* [3]>& view, int i) {
  return vec3(view(i, 0), view(i, 1), view(i, 2));
}
KOKKOS_FORCEINLINE_FUNCTION Mat3 mat3_at(const DeviceView<double* [3][3]>& view, int i) {
  Mat3 r;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      r(a, b) = view(i, a, b);
  return r;
}
KOKKOS_FORCEINLINE_FUNCTION void store_mat3(const DeviceView<double* [3][3]>& view, int i, const Mat3& m) {
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      view(i, a, b) = m(a, b);
}
// A symmetric matrix as six values: xx, yy, zz, yz, xz, xy.
KOKKOS_FORCEINLINE_FUNCTION Mat3 symmetric_at(const DeviceView<double* [6]>& view, int i) {
  Mat3 r;
  r(0, 0) = view(i, 0);
  r(1, 1) = view(i, 1);
  r(2, 2) = view(i, 2);
  r(1, 2) = r(2, 1) = view(i, 3);
  r(0, 2) = r(2, 0) = view(i, 4);
  r(0, 1) = r(1, 0) = view(i, 5);
  return r;
}
KOKKOS_FORCEINLINE_FUNCTION void store_symmetric(const DeviceView<double* [6]>& view, int i, const Mat3& m) {
  view(i, 0) = m(0, 0);
  view(i, 1) = m(1, 1);
  view(i, 2) = m(2, 2);
  view(i, 3) = m(1, 2);
  view(i, 4) = m(0, 2);
  view(i, 5) = m(0, 1);
}

} // namespace ipg
