// The benchmark harness's metrics (METHOD.md section 6) on hand-made inputs.
#include "benchmarks/bench_common.hpp"
#include <cmath>
#include <gtest/gtest.h>

namespace ipg::bench {
namespace {

Trajectory two_particles(const std::vector<std::vector<double>>& frames) {
  Trajectory t;
  t.mass = {1.0, 3.0};
  for (std::size_t f = 0; f < frames.size(); ++f) {
    t.times.push_back(0.04 * f);
    t.positions.push_back(frames[f]);
  }
  return t;
}

TEST(BenchMetrics, DriftOfARigidShiftIsTheShiftForBothMeasures) {
  const Trajectory reference = two_particles({{0, 0, 0, 1, 0, 0}, {0, 0, 0, 1, 0, 0}, {0, 0, 0, 1, 0, 0}});
  const Trajectory shifted = two_particles({{0, 0, 0, 1, 0, 0}, {0, 0.3, 0, 1, 0.3, 0}, {0, 0.1, 0, 1, 0.1, 0}});
  const Drift d = drift(shifted, reference, 2.0);
  EXPECT_EQ(d.frames, 2); // frame 0 is excluded
  EXPECT_NEAR(d.comd, (0.3 + 0.1) / 2 / 2.0, 1e-15);
  EXPECT_NEAR(d.mwrmsd, (0.3 + 0.1) / 2 / 2.0, 1e-15);
}

TEST(BenchMetrics, OpposedMotionAboutTheCentreOfMassHasNoComDriftButRmsDrift) {
  const Trajectory reference = two_particles({{0, 0, 0, 1, 0, 0}, {0, 0, 0, 1, 0, 0}});
  // Mass 1 moves +0.3, mass 3 moves -0.1: the centre of mass stays.
  const Trajectory moved = two_particles({{0, 0, 0, 1, 0, 0}, {0, 0, 0.3, 1, 0, -0.1}});
  const Drift d = drift(moved, reference, 1.0);
  EXPECT_NEAR(d.comd, 0.0, 1e-15);
  EXPECT_NEAR(d.mwrmsd, std::sqrt((1 * 0.09 + 3 * 0.01) / 4), 1e-15);
}

TEST(BenchMetrics, BmfGateFailsWhenMoreThanHalfTheStepsClampMostMass) {
  RunSummary s;
  for (double b : {0.6, 0.7, 0.1}) {
    StepRecord r;
    r.bmf = b;
    s.records.push_back(r);
  }
  BmfGate gate = bmf_gate(s);
  EXPECT_FALSE(gate.pass);
  EXPECT_NEAR(gate.share_over_half, 2.0 / 3.0, 1e-15);
  EXPECT_DOUBLE_EQ(gate.max_bmf, 0.7);
  s.records[1].bmf = 0.5; // exactly 0.5 is not over
  EXPECT_TRUE(bmf_gate(s).pass);
  s.diverged = true; // a lost state fails whatever its BMF
  EXPECT_FALSE(bmf_gate(s).pass);
}

TEST(BenchMetrics, NormalisedAucIsTheMeanHeightOfTheCurve) {
  EXPECT_DOUBLE_EQ(normalised_auc({{1, 0.2}, {4, 0.2}, {20, 0.2}}), 0.2);
  EXPECT_DOUBLE_EQ(normalised_auc({{1, 0.0}, {3, 1.0}}), 0.5);
  EXPECT_DOUBLE_EQ(normalised_auc({{2, 0.7}}), 0.7);
}

TEST(BenchMetrics, FittedOrderRecoversAPowerLaw) {
  EXPECT_NEAR(fitted_order({0.1, 0.05, 0.025}, {3e-2, 7.5e-3, 1.875e-3}), 2.0, 1e-12);
  EXPECT_TRUE(std::isnan(fitted_order({0.1}, {1.0})));
}

TEST(BenchMetrics, MethodSpecsAreCheckedBeforeAnythingRuns) {
  const Method m = parse_method("implicit:jvp=fd,preconditioner=chebyshev");
  SceneDescription scene;
  apply_method(scene, m);
  EXPECT_EQ(scene.integrator, Integrator::Implicit);
  EXPECT_EQ(scene.implicit.jvp, "fd");
  EXPECT_EQ(scene.implicit.preconditioner, "chebyshev");
  EXPECT_THROW(parse_method("implicit:jvpp=fd"), std::invalid_argument);
  EXPECT_THROW(parse_method("explicit:jvp=fd"), std::invalid_argument);
  EXPECT_THROW(parse_method("rk4"), std::invalid_argument);
  EXPECT_THROW(parse_list("1,x,3", "--ks"), std::invalid_argument);
}

} // namespace
} // namespace ipg::bench
