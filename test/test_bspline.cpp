#include "kernels/bspline.hpp"
#include <gtest/gtest.h>
#include <random>

using namespace ipg;

template <class Shape> void check_partition_and_gradients() {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(2.0, 8.0);
  const double h = 0.1, inv_h = 1.0 / h;
  for (int trial = 0; trial < 200; ++trial) {
    const Vec3 x = vec3(u(rng) * h, u(rng) * h, u(rng) * h);
    const Stencil<Shape> st(x, inv_h);
    double sum = 0;
    Vec3 grad_sum = zero_vec3();
    Vec3 first_moment = zero_vec3();
    for (int i = 0; i < Shape::support; ++i)
      for (int j = 0; j < Shape::support; ++j)
        for (int k = 0; k < Shape::support; ++k) {
          sum += st.weight(i, j, k);
          grad_sum = grad_sum + st.gradient(i, j, k);
          const Vec3 xi = vec3((st.base[0] + i) * h, (st.base[1] + j) * h, (st.base[2] + k) * h);
          first_moment = first_moment + st.weight(i, j, k) * (xi - x);
          EXPECT_GE(st.weight(i, j, k), 0.0);
        }
    EXPECT_NEAR(sum, 1.0, 1e-14);
    for (int d = 0; d < 3; ++d) {
      EXPECT_NEAR(grad_sum[d], 0.0, 1e-12 * inv_h);
      // Linear completeness (APIC needs it): sum w (x_I - x_p) = 0.
      EXPECT_NEAR(first_moment[d], 0.0, 1e-14);
    }
  }
}

TEST(BSpline, QuadraticPartitionOfUnityAndZeroGradientSum) {
  check_partition_and_gradients<QuadraticBSpline>();
}
TEST(BSpline, CubicPartitionOfUnityAndZeroGradientSum) {
  check_partition_and_gradients<CubicBSpline>();
}

// The weight gradient against central differences of the weight of a fixed node.
template <class Shape> void check_gradient_fd() {
  const double h = 0.1, inv_h = 1.0 / h, eps = 1e-6;
  const Vec3 x = vec3(0.4321, 0.5555, 0.6173);
  const Stencil<Shape> st(x, inv_h);
  for (int i = 0; i < Shape::support; ++i)
    for (int j = 0; j < Shape::support; ++j)
      for (int k = 0; k < Shape::support; ++k) {
        const int node[3] = {st.base[0] + i, st.base[1] + j, st.base[2] + k};
        for (int d = 0; d < 3; ++d) {
          Vec3 xp = x, xm = x;
          xp[d] += eps;
          xm[d] -= eps;
          auto weight_of_node = [&](const Vec3& y) {
            const Stencil<Shape> s(y, inv_h);
            const int a = node[0] - s.base[0], b = node[1] - s.base[1], c = node[2] - s.base[2];
            if (a < 0 || b < 0 || c < 0 || a >= Shape::support || b >= Shape::support || c >= Shape::support)
              return 0.0;
            return s.weight(a, b, c);
          };
          const double fd = (weight_of_node(xp) - weight_of_node(xm)) / (2 * eps);
          EXPECT_NEAR(st.gradient(i, j, k)[d], fd, 1e-6);
        }
      }
}
TEST(BSpline, QuadraticGradientMatchesFiniteDifferences) {
  check_gradient_fd<QuadraticBSpline>();
}
TEST(BSpline, CubicGradientMatchesFiniteDifferences) {
  check_gradient_fd<CubicBSpline>();
}

// The APIC inertia tensor: sum w (x_I - x_p)(x_I - x_p)^T = D = h^2 / factor I.
template <class Shape> void check_inertia() {
  const double h = 0.1;
  const Vec3 x = vec3(0.4321, 0.5555, 0.6173);
  const Stencil<Shape> st(x, 1.0 / h);
  Mat3 d = zero_mat3();
  for (int i = 0; i < Shape::support; ++i)
    for (int j = 0; j < Shape::support; ++j)
      for (int k = 0; k < Shape::support; ++k) {
        const Vec3 dx =
            vec3((st.base[0] + i) * h - x[0], (st.base[1] + j) * h - x[1], (st.base[2] + k) * h - x[2]);
        d = d + st.weight(i, j, k) * outer(dx, dx);
      }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      EXPECT_NEAR(d(a, b), a == b ? h * h / Shape::inverse_D_factor : 0.0, 1e-15);
}
TEST(BSpline, QuadraticApicInertia) {
  check_inertia<QuadraticBSpline>();
}
TEST(BSpline, CubicApicInertia) {
  check_inertia<CubicBSpline>();
}
