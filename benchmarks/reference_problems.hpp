#pragma once
// Problems with known answers, for error norms and convergence orders:
//   bar:        axial vibration of an elastic bar (nu = 0, one end fixed) in its first
//               mode, against u = U sin(pi X / 2L) sin(w t), w = pi c / 2L;
//   cantilever: a beam clamped at one end, sagging under gravity to steady state,
//               against Euler-Bernoulli (and Timoshenko) tip deflection;
//   free fall:  a body in uniform gravity, against x0 + v0 t + g t^2 / 2;
//   spin:       a free body spinning about its axis: angular momentum is conserved
//               and the rotation angle is w t (up to the tiny centrifugal stretch).
#include "benchmarks/bench_common.hpp"
#include <array>
#include <vector>

namespace ipg::bench {

struct BarSetup {
  Method method;
  double h = 0.05;
  double courant = 1.0; // dt ~ courant * h / c, rounded so that dt divides T / 16
  int particles_per_cell = 2;
  double periods = 2.0;
};
struct BarResult {
  double dt = 0, period_exact = 0, amplitude = 0;
  double period_measured = 0;                 // from zero crossings of q; NaN under a period
  double max_error = 0, rms_error = 0;        // modal amplitude vs analytic, divided by U
  std::vector<double> frame_q;                // modal amplitude at t = f T / 16
  std::vector<std::array<double, 3>> history; // t, q, q exact at every step
  RunSummary summary;
};
BarResult run_bar(const BarSetup& setup);
// Largest |q_f - q_f^reference| / U over the frames both runs have.
double bar_difference(const BarResult& run, const BarResult& reference);

struct CantileverSetup {
  Method method;
  double h = 0.02;
  double dt = 5e-3;
  int particles_per_cell = 2;
  double duration = 1.0;
  double damping_rate = 20.0; // grid velocity decays as exp(-rate t): relaxation to rest
};
struct CantileverResult {
  double tip_deflection = 0, euler_bernoulli = 0, timoshenko = 0;
  double relative_error = 0;    // against Euler-Bernoulli
  double tip_speed = 0;         // at the end: ~0 at steady state
  double last_tenth_change = 0; // deflection change over the last 10% of the run, relative
  RunSummary summary;
};
CantileverResult run_cantilever(const CantileverSetup& setup);

enum class RigidKind { FreeFall, Spin };
struct RigidSetup {
  RigidKind kind = RigidKind::FreeFall;
  Method method;
  double dt = 1e-3;
  double h = 0.04;
  int particles_per_cell = 2;
  double duration = 0.4;
};
struct RigidResult {
  double com_error = 0;              // max |x_com - exact| [m]
  double angular_momentum_drift = 0; // max |L - L0| / |L0| (spin)
  double angle_error = 0;            // max |theta - w t| [rad] (spin)
  RunSummary summary;
};
RigidResult run_rigid(const RigidSetup& setup);

} // namespace ipg::bench
