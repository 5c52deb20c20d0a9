// Runs the same stiff elastic scene with 1 and 2 OpenMP threads, each in its own
// process (Kokkos fixes the thread count at start), and compares the final states.
// The coloured P2G sums in the same order on any thread count and nothing else in an
// explicit step reduces across particles into the state, so the states are equal to
// the bit (the atomic scatter agreed to round-off only).
#include "solvers/explicit_solver.hpp"
#include "test/test_helpers.hpp"
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

using namespace ipg;

namespace {

int emit(const std::string& path) {
  SceneDescription scene = test_support::cube_scene(2e5, 2e-4);
  scene.gravity = {0, 0, -9.8};
  scene.shapes[0].velocity = {0.5, 0.0, -1.0};
  BoundaryCondition walls;
  walls.kind = BoundaryKind::BoundingBox;
  scene.boundary_conditions = {walls};
  SimulationState state(scene);
  ExplicitSolver solver(state);
  for (int n = 0; n < 300; ++n)
    if (!solver.step(n * 2e-4, 2e-4).converged) return 3;
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.v);
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(x.data()), sizeof(double) * 3 * state.particles.count);
  out.write(reinterpret_cast<const char*>(v.data()), sizeof(double) * 3 * state.particles.count);
  std::printf("threads=%d particles=%d\n", ExecSpace::concurrency(), state.particles.count);
  return out ? 0 : 4;
}

std::vector<double> load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<double> data;
  double value;
  while (in.read(reinterpret_cast<char*>(&value), sizeof value))
    data.push_back(value);
  return data;
}

} // namespace

int main(int argc, char** argv) {
  if (argc >= 3 && std::string(argv[1]) == "--emit") {
    Kokkos::ScopeGuard kokkos(argc, argv);
    return emit(argv[2]);
  }
  const std::string self = argv[0];
  const std::string one = "thread_consistency_1.bin", two = "thread_consistency_2.bin";
  if (std::system((self + " --emit " + one + " --kokkos-threads=1").c_str()) != 0 ||
      std::system((self + " --emit " + two + " --kokkos-threads=2").c_str()) != 0) {
    std::printf("FAILED: a child run failed\n");
    return 1;
  }
  const std::vector<double> a = load(one), b = load(two);
  if (a.empty() || a.size() != b.size()) {
    std::printf("FAILED: outputs differ in size (%zu vs %zu)\n", a.size(), b.size());
    return 1;
  }
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    worst = std::max(worst, std::abs(a[i] - b[i]));
    scale = std::max(scale, std::abs(a[i]));
  }
  std::printf("max |1 thread - 2 threads| = %.3e (scale %.3g)\n", worst, scale);
  const bool ok = worst == 0;
  std::printf("%s\n", ok ? "1 passed, 0 failed" : "0 passed, 1 failed");
  return ok ? 0 : 1;
}
