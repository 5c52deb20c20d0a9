#pragma once
// Tensor-product B-spline weights and gradients for particle-grid transfers.
// N(d) is evaluated at d = (x_p - x_I) / h, so dN/dd / h = dw_Ip / dx_p = grad w_Ip.
#include "core/math3.hpp"

namespace ipg {

struct QuadraticBSpline {
  static constexpr int support = 3;
  // APIC inertia-like tensor D_p = h^2 / 4 I, so C_p = (4 / h^2) B_p.
  static constexpr double inverse_D_factor = 4.0;
  // The first stencil node at xi = x / h.
  KOKKOS_INLINE_FUNCTION static int base_node(double xi) { return static_cast<int>(kmath::floor(xi - 0.5)); }
  KOKKOS_INLINE_FUNCTION static void weights_1d(double xi, int& base, double w[3], double dw[3]) {
    base = base_node(xi);
    const double fx = xi - base; // in [0.5, 1.5)
    w[0] = 0.5 * (1.5 - fx) * (1.5 - fx);
    w[1] = 0.75 - (fx - 1.0) * (fx - 1.0);
    w[2] = 0.5 * (fx - 0.5) * (fx - 0.5);
    dw[0] = fx - 1.5;
    dw[1] = -2.0 * (fx - 1.0);
    dw[2] = fx - 0.5;
  }
};

struct CubicBSpline {
  static constexpr int support = 4;
  static constexpr double inverse_D_factor = 3.0; // D_p = h^2 / 3 I
  KOKKOS_INLINE_FUNCTION static int base_node(double xi) { return static_cast<int>(kmath::floor(xi)) - 1; }
  KOKKOS_INLINE_FUNCTION static void weights_1d(double xi, int& base, double w[4], double dw[4]) {
    base = base_node(xi);
    for (int i = 0; i < 4; ++i) {
      const double d = xi - (base + i);
      const double ad = kmath::fabs(d);
      const double sign = d < 0 ? -1.0 : 1.0;
      if (ad < 1.0) {
        w[i] = 0.5 * ad * ad * ad - d * d + 2.0 / 3.0;
        dw[i] = 1.5 * d * ad - 2.0 * d;
      } else if (ad < 2.0) {
        const double r = 2.0 - ad;
        w[i] = r * r * r / 6.0;
        dw[i] = -0.5 * r * r * sign;
      } else {
        w[i] = 0.0;
        dw[i] = 0.0;
      }
    }
  }
};

// The per-axis weights of one particle; the 3-D weight of offset (a, b, c) is
// w[0][a] w[1][b] w[2][c].
template <class Shape> struct Stencil {
  static constexpr int S = Shape::support;
  int base[3];
  double w[3][S];
  double dw[3][S]; // already divided by h

  KOKKOS_FORCEINLINE_FUNCTION Stencil(const Vec3& x, double inv_h) {
    for (int d = 0; d < 3; ++d) {
      Shape::weights_1d(x[d] * inv_h, base[d], w[d], dw[d]);
      for (int i = 0; i < S; ++i)
        dw[d][i] *= inv_h;
    }
  }
  KOKKOS_INLINE_FUNCTION double weight(int a, int b, int c) const { return w[0][a] * w[1][b] * w[2][c]; }
  KOKKOS_INLINE_FUNCTION Vec3 gradient(int a, int b, int c) const {
    return vec3(dw[0][a] * w[1][b] * w[2][c], w[0][a] * dw[1][b] * w[2][c], w[0][a] * w[1][b] * dw[2][c]);
  }
};

} // namespace ipg
