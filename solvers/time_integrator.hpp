#pragma once
// What every integrator offers the time loop: one step, its outcome and timers.
#include <chrono>
#include <map>
#include <string>
#include <vector>

namespace ipg {

// Wall-clock seconds per named phase (P2G, grid, G2P, residual, ...).
class PhaseTimers {
public:
  void add(const std::string& phase, double seconds) { seconds_[phase] += seconds; }
  const std::map<std::string, double>& seconds() const { return seconds_; }
  void clear() { seconds_.clear(); }

  // Times a scope: `auto t = timers.scope("p2g");`. Call fence() first inside
  // scopes that launch kernels so the time is the kernel's, not its launch's.
  class Scope {
  public:
    Scope(PhaseTimers& owner, std::string phase)
        : owner_(owner), phase_(std::move(phase)), start_(std::chrono::steady_clock::now()) {}
    ~Scope() {
      owner_.add(phase_, std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
    }

  private:
    PhaseTimers& owner_;
    std::string phase_;
    std::chrono::steady_clock::time_point start_;
  };
  Scope scope(const std::string& phase) { return Scope(*this, phase); }

private:
  std::map<std::string, double> seconds_;
};

struct StepOutcome {
  bool converged = true;   // false: the step must be rejected (state untouched)
  std::string failure;     // why it failed
  double clamped_mass = 0; // mass clamped back into the grid this step (BMF numerator)
  int newton_iterations = 0;
  int linear_iterations = 0;
  long long unknowns = 0; // implicit: the free DOFs of the step's Newton system
  int line_search_backtracks = 0;
  double residual_ratio = 0; // final ||R|| / ||R0||
  double residual_norm = 0;
  int steepest_descent_fallbacks = 0;
  int preconditioner_builds = 0;        // numeric set-ups of an assembled preconditioner
  int jacobian_products = 0;            // Hessian products (GMRES', the Newton direction checks')
  int jacobian_builds = 0;              // Newton matrices built (tangents, assembled product)
  bool conjugate_gradients = false;     // the Newton solves ran CG (else GMRES)
  int krylov_fallbacks = 0;             // CG solves that broke down and were re-solved by GMRES
  std::vector<double> residual_history; // |R| per Newton iterate, then the final one
};

class TimeIntegrator {
public:
  virtual ~TimeIntegrator() = default;
  virtual std::string name() const = 0;
  // Advances the state from t to t + dt. On failure the state is restored to t.
  virtual StepOutcome step(double t, double dt) = 0;
  // The explicit CFL step estimate for the current state.
  virtual double cfl_dt() const = 0;
  // What the integrator carries from step to step besides the particles (cost models,
  // running means that steer its choices), for checkpoints: a resumed run restores it
  // before its first step and then chooses as the uninterrupted run did.
  virtual std::map<std::string, double> carried_state() const { return {}; }
  virtual void restore_carried_state(const std::map<std::string, double>&) {}
  PhaseTimers& timers() { return timers_; }

protected:
  PhaseTimers timers_;
};

} // namespace ipg
