#include "benchmarks/bench_common.hpp"
#include "core/heap_tuning.hpp"
#include "core/summary_writer.hpp"
#include "core/thread_placement.hpp"
#include "solvers/simulation_state.hpp"
#include <Tpetra_Core.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

namespace ipg::bench {

Method parse_method(const std::string& spec) {
  Method m;
  m.label = spec;
  const std::size_t colon = spec.find(':');
  const std::string name = spec.substr(0, colon);
  if (name == "explicit")
    m.integrator = Integrator::Explicit;
  else if (name == "implicit")
    m.integrator = Integrator::Implicit;
  else
    throw std::invalid_argument("method '" + spec + "': expected explicit or implicit[:key=value,...]");
  if (colon == std::string::npos) return m;
  if (m.integrator == Integrator::Explicit)
    throw std::invalid_argument("method '" + spec + "': the explicit integrator takes no options");
  std::stringstream list(spec.substr(colon + 1));
  std::string item;
  while (std::getline(list, item, ',')) {
    const std::size_t eq = item.find('=');
    if (eq == std::string::npos)
      throw std::invalid_argument("method '" + spec + "': '" + item + "' is not key=value");
    m.options.emplace_back(item.substr(0, eq), item.substr(eq + 1));
  }
  SceneDescription probe; // reject unknown keys now, not after an hour of sweeping
  apply_method(probe, m);
  return m;
}

std::vector<Method> parse_methods(const Flags& flags, const std::vector<std::string>& defaults) {
  std::vector<std::string> specs = flags.all("method");
  if (specs.empty()) specs = defaults;
  std::vector<Method> methods;
  for (const std::string& spec : specs)
    methods.push_back(parse_method(spec));
  return methods;
}

void apply_method(SceneDescription& scene, const Method& method) {
  scene.integrator = method.integrator;
  ImplicitSettings& s = scene.implicit;
  auto boolean = [&](const std::string& key, const std::string& v) {
    if (v == "1" || v == "true") return true;
    if (v == "0" || v == "false") return false;
    throw std::invalid_argument("method '" + method.label + "': " + key + " expects true or false");
  };
  for (const auto& [key, value] : method.options) {
    if (key == "jvp")
      s.jvp = value;
    else if (key == "preconditioner")
      s.preconditioner = value;
    else if (key == "forcing")
      s.forcing = value;
    else if (key == "linear_tolerance")
      s.linear_tolerance = parse_list(value, "method '" + method.label + "': linear_tolerance").front();
    else if (key == "kinematics")
      s.kinematics = value;
    else if (key == "merit")
      s.merit = value;
    else if (key == "preconditioner_update")
      s.preconditioner_update = value;
    else if (key == "jacobian_update")
      s.jacobian_update = value;
    else if (key == "acceleration")
      s.acceleration = value;
    else if (key == "predictor")
      s.predictor = value;
    else if (key == "jacobian_product")
      s.jacobian_product = value;
    else if (key == "forcing_initial_tolerance")
      s.forcing_initial_tolerance =
          parse_list(value, "method '" + method.label + "': forcing_initial_tolerance").front();
    else if (key == "forcing_safeguard")
      s.forcing_safeguard = parse_list(value, "method '" + method.label + "': forcing_safeguard").front();
    else if (key == "parameter_file")
      s.parameter_file = value;
    else if (key == "gmres_orthogonalization")
      s.gmres_orthogonalization = value;
    else if (key == "krylov")
      s.krylov = value;
    else if (key == "gmres_restart")
      s.gmres_restart =
          static_cast<int>(parse_list(value, "method '" + method.label + "': gmres_restart").front());
    else if (key == "project_spd")
      s.project_spd = boolean(key, value);
    else if (key == "rtol")
      s.rtol = parse_list(value, "method '" + method.label + "': rtol").front();
    else
      throw std::invalid_argument("method '" + method.label + "': unknown option '" + key + "'");
  }
  validate_scene(scene);
}

RecordedRun run_recorded(const SceneDescription& scene, double wall_limit_seconds, bool progress,
                         const std::function<void(SimulationState&)>& initialise,
                         const std::function<void(const SimulationState&, double)>& on_step) {
  RecordedRun run;
  RunOptions options;
  options.progress = progress;
  options.wall_limit_seconds = wall_limit_seconds;
  options.initialise = initialise;
  options.on_step = on_step;
  options.on_frame = [&run](const SimulationState& state, int, double t) {
    // In input order: runs sort their particles again as they move, each when it needs to.
    const Particles& p = state.particles;
    run.frames.times.push_back(t);
    run.frames.positions.push_back(host_rows_by_id(p.x, p));
    if (run.frames.mass.empty()) run.frames.mass = host_rows_by_id(p.mass, p);
  };
  run.summary = run_simulation(scene, options);
  return run;
}

Drift drift(const Trajectory& run, const Trajectory& reference, double grid_lim) {
  Drift d;
  const std::size_t frames = std::min(run.positions.size(), reference.positions.size());
  const std::size_t count = reference.mass.size();
  if (run.mass.size() != count) throw std::invalid_argument("drift: runs have different particles");
  double total_mass = 0;
  for (double m : reference.mass)
    total_mass += m;
  for (std::size_t f = 1; f < frames; ++f) {
    const std::vector<double>&a = run.positions[f], &b = reference.positions[f];
    double com[3] = {0, 0, 0}, squared = 0;
    for (std::size_t p = 0; p < count; ++p)
      for (int k = 0; k < 3; ++k) {
        const double delta = a[3 * p + k] - b[3 * p + k];
        com[k] += reference.mass[p] * delta;
        squared += reference.mass[p] * delta * delta;
      }
    d.comd += std::sqrt(com[0] * com[0] + com[1] * com[1] + com[2] * com[2]) / total_mass;
    d.mwrmsd += std::sqrt(squared / total_mass);
    ++d.frames;
  }
  if (d.frames > 0) {
    d.comd /= d.frames * grid_lim;
    d.mwrmsd /= d.frames * grid_lim;
  }
  return d;
}

BmfGate bmf_gate(const RunSummary& summary) {
  BmfGate gate;
  int over = 0;
  for (const StepRecord& r : summary.records) {
    gate.max_bmf = std::max(gate.max_bmf, r.bmf);
    if (r.bmf > 0.5) ++over;
  }
  gate.share_over_half = summary.records.empty() ? 0.0 : static_cast<double>(over) / summary.records.size();
  gate.pass = !summary.diverged && !summary.records.empty() && gate.share_over_half <= 0.5;
  return gate;
}

double normalised_auc(const std::vector<std::pair<double, double>>& k_value) {
  if (k_value.empty()) return 0.0;
  if (k_value.size() == 1) return k_value.front().second;
  double area = 0;
  for (std::size_t i = 1; i < k_value.size(); ++i)
    area += 0.5 * (k_value[i].second + k_value[i - 1].second) * (k_value[i].first - k_value[i - 1].first);
  return area / (k_value.back().first - k_value.front().first);
}

double fitted_order(const std::vector<double>& x, const std::vector<double>& error) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  for (std::size_t i = 0; i < x.size() && i < error.size(); ++i) {
    if (!(error[i] > 0) || !(x[i] > 0)) continue;
    const double lx = std::log(x[i]), ly = std::log(error[i]);
    sx += lx;
    sy += ly;
    sxx += lx * lx;
    sxy += lx * ly;
    ++n;
  }
  if (n < 2) return std::nan("");
  return (n * sxy - sx * sy) / (n * sxx - sx * sx);
}

std::vector<double> parse_list(const std::string& text, const std::string& flag) {
  std::vector<double> values;
  std::stringstream list(text);
  std::string item;
  while (std::getline(list, item, ',')) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !std::isfinite(v))
      throw std::invalid_argument(flag + ": '" + item + "' is not a number");
    values.push_back(v);
  }
  if (values.empty()) throw std::invalid_argument(flag + ": empty list");
  return values;
}

std::string format_number(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

CsvTable::CsvTable(std::string path, std::vector<std::string> columns)
    : path_(std::move(path)), columns_(std::move(columns)) {
  for (std::size_t i = 0; i < columns_.size(); ++i)
    text_ += (i ? "," : "") + columns_[i];
  text_ += "\n";
  write_file_atomically(path_, text_);
}

void CsvTable::add(const std::map<std::string, std::string>& row) {
  for (const auto& entry : row)
    if (std::find(columns_.begin(), columns_.end(), entry.first) == columns_.end())
      throw std::invalid_argument("CSV " + path_ + ": no column '" + entry.first + "'");
  for (std::size_t i = 0; i < columns_.size(); ++i) {
    const auto it = row.find(columns_[i]);
    std::string value = it == row.end() ? std::string() : it->second;
    if (value.find_first_of(",\"\n") != std::string::npos) { // RFC 4180 quoting
      std::string quoted = "\"";
      for (char c : value)
        quoted += c == '"' ? std::string("\"\"") : std::string(1, c == '\n' ? ' ' : c);
      value = quoted + "\"";
    }
    text_ += (i ? "," : "") + value;
  }
  text_ += "\n";
  write_file_atomically(path_, text_);
}

Flags::Flags(int argc, char** argv, const std::vector<std::string>& known, const std::string& usage)
    : usage_(std::string("usage: ") + argv[0] + " " + usage) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--kokkos", 0) == 0) continue;
    if (a == "--help" || a == "-h") fail("");
    if (a.rfind("--", 0) != 0) fail("unexpected argument '" + a + "'");
    const std::string name = a.substr(2);
    if (std::find(known.begin(), known.end(), name) == known.end()) fail("unknown flag '" + a + "'");
    const bool has_value = i + 1 < argc && std::string(argv[i + 1]).rfind("--", 0) != 0;
    values_.emplace(name, has_value ? argv[++i] : "1");
  }
}

std::string Flags::get(const std::string& name, const std::string& fallback) const {
  const auto it = values_.find(name);
  return it == values_.end() ? fallback : it->second;
}

std::string Flags::required(const std::string& name) const {
  if (!has(name)) fail("--" + name + " is required");
  return get(name, "");
}

double Flags::number(const std::string& name, double fallback) const {
  if (!has(name)) return fallback;
  const std::vector<double> values = parse_list(get(name, ""), "--" + name);
  if (values.size() != 1) fail("--" + name + " takes one number");
  return values.front();
}

std::vector<std::string> Flags::all(const std::string& name) const {
  std::vector<std::string> out;
  for (auto [it, end] = values_.equal_range(name); it != end; ++it)
    out.push_back(it->second);
  return out;
}

bool Flags::has(const std::string& name) const {
  return values_.count(name) > 0;
}

void Flags::fail(const std::string& problem) const {
  if (!problem.empty()) std::fprintf(stderr, "error: %s\n", problem.c_str());
  std::fprintf(stderr, "%s\n", usage_.c_str());
  std::exit(2);
}

int tool_main(int argc, char** argv, const std::vector<std::string>& known, const std::string& usage,
              const std::function<int(const Flags&)>& body) {
  apply_default_thread_placement(argv);
  keep_freed_heap_memory();
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const Flags flags(argc, argv, known, usage);
  try {
    return body(flags);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

std::map<std::string, std::string> cost_columns(const RunSummary& s) {
  return {{"wall_seconds", format_number(s.wall_seconds)},
          {"steps", std::to_string(s.steps)},
          {"rejected", std::to_string(s.rejected_steps)},
          {"newton", std::to_string(s.total_newton)},
          {"gmres", std::to_string(s.total_linear)},
          {"particles", std::to_string(s.particle_count)},
          {"unknowns", mean_unknowns(s) > 0 ? format_number(mean_unknowns(s)) : ""}};
}

const std::vector<std::string>& phase_column_names() {
  static const std::vector<std::string> names = {"t_linear_solve",
                                                 "t_jacobian_products",
                                                 "t_preconditioner_apply",
                                                 "t_preconditioner_setup",
                                                 "t_tangent_assembly",
                                                 "t_krylov_overhead",
                                                 "t_residual",
                                                 "t_p2g",
                                                 "t_dof_setup",
                                                 "t_g2p",
                                                 "t_jacobian_setup",
                                                 "t_particle_ops",
                                                 "t_layout_rebuild",
                                                 "t_grid_fit"};
  return names;
}

std::map<std::string, std::string> phase_columns(const RunSummary& s) {
  std::map<std::string, std::string> row;
  for (const std::string& column : phase_column_names()) {
    auto it = s.phase_seconds.find(column.substr(2));
    row[column] = format_number(it == s.phase_seconds.end() ? 0.0 : it->second);
  }
  return row;
}

} // namespace ipg::bench
