// Performance checks (ctest label perf): the stability and accuracy claims the
// benchmark harness makes, at sizes CI can afford. Timing stays in the benchmarks.
#include "benchmarks/bench_common.hpp"
#include "benchmarks/reference_problems.hpp"
#include "drivers/scenes.hpp"
#include <gtest/gtest.h>

namespace ipg::bench {
namespace {

int all_steps_converged(const RunSummary& s) {
  return !s.diverged && s.rejected_steps == 0;
}

// METHOD.md section 6 at k = 20 (dt = 2e-3) on the stiff scene, two frames (0.08 s).
TEST(Perf, StiffSceneImplicitPassesBmfGateAtK20WhereExplicitFails) {
  SceneDescription scene = stiff_impulse_scene(1);
  scene.frame_num = 2;
  rescale_time_step(scene, 20 * 1e-4);
  SceneDescription implicit_scene = scene, explicit_scene = scene;
  apply_method(implicit_scene, parse_method("implicit"));
  apply_method(explicit_scene, parse_method("explicit"));
  const RecordedRun implicit_run = run_recorded(implicit_scene, 0, false);
  const RecordedRun explicit_run = run_recorded(explicit_scene, 0, false);
  const BmfGate implicit_gate = bmf_gate(implicit_run.summary), explicit_gate = bmf_gate(explicit_run.summary);
  EXPECT_TRUE(implicit_gate.pass) << "implicit: share of steps with BMF > 0.5 = " << implicit_gate.share_over_half;
  EXPECT_EQ(implicit_gate.max_bmf, 0.0) << "the implicit run clamped mass";
  EXPECT_TRUE(all_steps_converged(implicit_run.summary))
      << implicit_run.summary.rejected_steps << " rejected steps; " << implicit_run.summary.failure;
  EXPECT_EQ(implicit_run.summary.steps, 40);
  EXPECT_FALSE(explicit_gate.pass) << "explicit: share of steps with BMF > 0.5 = " << explicit_gate.share_over_half
                                   << (explicit_run.summary.diverged ? " (diverged)" : "");
}

BarResult implicit_bar(double h, double courant) {
  BarSetup setup;
  setup.method = parse_method("implicit");
  setup.h = h;
  setup.courant = courant;
  setup.periods = 1.0;
  BarResult r = run_bar(setup);
  EXPECT_TRUE(all_steps_converged(r.summary))
      << "h = " << h << ", courant " << courant << ": " << r.summary.failure;
  return r;
}

// Against the analytic mode, refining h and dt together (Courant number 2, beyond
// the explicit limit) shrinks the error at first order: the clamped end sits on
// grid nodes whose B-spline support reaches into the bar, an O(h) error in its
// effective length that dominates the phase (benchmarks/README.md).
TEST(Perf, ImplicitBarErrorAgainstAnalyticDecreasesAtFirstOrder) {
  const std::vector<double> hs = {0.1, 0.05, 0.025};
  std::vector<double> errors;
  for (double h : hs)
    errors.push_back(implicit_bar(h, 2.0).max_error);
  for (std::size_t i = 1; i < errors.size(); ++i)
    EXPECT_LT(errors[i], errors[i - 1]);
  EXPECT_GT(fitted_order(hs, errors), 0.9) << "errors " << errors[0] << ", " << errors[1] << ", " << errors[2];
}

} // namespace
} // namespace ipg::bench
