#pragma once
// What the benchmark tools share: integrator "methods" from the command line, runs
// that record particle positions at frame times, the paper's stability metrics
// (METHOD.md section 6), convergence orders, and CSV output.
#include "core/scene.hpp"
#include "solvers/simulation.hpp"
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace ipg::bench {

// An integrator and its options: "explicit", "implicit", or
// "implicit:jvp=fd,preconditioner=chebyshev,forcing=constant" (keys: jvp,
// preconditioner, forcing, linear_tolerance, kinematics, merit, acceleration,
// jacobian_product, krylov, gmres_restart, gmres_orthogonalization, forcing_initial_tolerance, forcing_safeguard,
// project_spd, preconditioner_update, jacobian_update, parameter_file). The spec is also the method's label.
struct Method {
  std::string label;
  Integrator integrator = Integrator::Implicit;
  std::vector<std::pair<std::string, std::string>> options;
};
Method parse_method(const std::string& spec); // throws std::invalid_argument
// Every --method of `flags` (or `defaults` when there is none), all parsed before
// anything runs so that a bad spec never costs a sweep.
class Flags;
std::vector<Method> parse_methods(const Flags& flags, const std::vector<std::string>& defaults);
void apply_method(SceneDescription& scene, const Method& method);

// Particle positions at every frame time (frame 0 included).
struct Trajectory {
  std::vector<double> times;
  std::vector<std::vector<double>> positions; // per frame: 3 * count
  std::vector<double> mass;
};

struct RecordedRun {
  RunSummary summary;
  Trajectory frames;
};
RecordedRun run_recorded(const SceneDescription& scene, double wall_limit_seconds, bool progress,
                         const std::function<void(SimulationState&)>& initialise = {},
                         const std::function<void(const SimulationState&, double)>& on_step = {});

// Drift of a run from a reference run of the same particles, averaged over the
// frames both have (frame 0 excluded) and divided by grid_lim: COMD is the
// centre-of-mass distance, mwRMSD the mass-weighted RMS particle deviation.
struct Drift {
  double comd = 0, mwrmsd = 0;
  int frames = 0;
};
Drift drift(const Trajectory& run, const Trajectory& reference, double grid_lim);

// The BMF gate: a run fails when more than half its steps have BMF_t > 0.5. A run
// that stopped on a non-finite state fails too (its state is lost).
struct BmfGate {
  double share_over_half = 0; // share of steps with BMF_t > 0.5
  double max_bmf = 0;
  bool pass = false;
};
BmfGate bmf_gate(const RunSummary& summary);

// Area under value(k) by the trapezoid rule, divided by the k range (so a constant
// drift d has AUC d). Points must be sorted by k; one point gives its value.
double normalised_auc(const std::vector<std::pair<double, double>>& k_value);

// Least-squares slope of log(error) against log(x): the observed order when x is
// the step or the spacing. Non-positive errors are skipped.
double fitted_order(const std::vector<double>& x, const std::vector<double>& error);

// "1,2,4" -> {1, 2, 4}; throws std::invalid_argument naming the flag.
std::vector<double> parse_list(const std::string& text, const std::string& flag);
std::string format_number(double x);

// A CSV file rewritten (atomically) after every row, so a long sweep that is
// stopped keeps what it measured.
class CsvTable {
public:
  CsvTable(std::string path, std::vector<std::string> columns);
  void add(const std::map<std::string, std::string>& row); // unknown column: throws
private:
  std::string path_, text_;
  std::vector<std::string> columns_;
};

// Minimal flag parser for the benchmark tools: "--name value" (a flag followed by
// another flag or nothing is "1"), repeated flags kept, unknown names rejected,
// Kokkos' own --kokkos-* flags skipped.
class Flags {
public:
  Flags(int argc, char** argv, const std::vector<std::string>& known, const std::string& usage);
  std::string get(const std::string& name, const std::string& fallback) const;
  std::string required(const std::string& name) const; // fails with the usage when absent
  double number(const std::string& name, double fallback) const;
  std::vector<std::string> all(const std::string& name) const;
  bool has(const std::string& name) const;
  [[noreturn]] void fail(const std::string& problem) const;

private:
  std::string usage_;
  std::multimap<std::string, std::string> values_;
};

// A benchmark tool's main: brings up MPI and Kokkos, parses the flags, runs `body`
// and turns an exception into "error: ..." and exit code 1.
int tool_main(int argc, char** argv, const std::vector<std::string>& known, const std::string& usage,
              const std::function<int(const Flags&)>& body);

// The cost columns every run row carries: wall_seconds, steps, rejected, newton,
// gmres, particles.
// Seconds per solver phase (summary.json's phase_seconds), as t_<phase> columns.
const std::vector<std::string>& phase_column_names();
std::map<std::string, std::string> phase_columns(const RunSummary& s);
std::map<std::string, std::string> cost_columns(const RunSummary& summary);

} // namespace ipg::bench
