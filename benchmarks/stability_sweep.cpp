// The paper's stability protocol (METHOD.md section 6) plus error against a
// converged reference, for one scene and any number of integrator methods:
//   stability_sweep --scene stiff_impulse|pillow_drop|bread_tear|ficus_physgaussian --out DIR
//       [--model PLY_OR_DIR] (a 3DGS model as the particles: ficus_physgaussian needs one)
//       [--method explicit] [--method implicit[:key=value,...]] ...
//       [--ks 1,2,4,...] [--explicit-ks LIST] [--implicit-ks LIST] [--ppc 1] [--frames N]
//       [--E 1e3,1e4,...] [--timeout S] [--reference-dt S] [--repeats N] [--verbose] [--print-cfl-k]
// Each run uses dt = k * 1e-4 s with the frame time fixed and impulses scaled by 1/k;
// with --repeats N its wall time is the median of N runs (wall_runs lists them).
// The reference is an explicit run at min(0.5e-4 s, CFL/2) on the same grid.
// Writes DIR/runs.csv (one row per run) and DIR/summary.csv (k_max, Fail%, AUC).
#include "benchmarks/bench_common.hpp"
#include "drivers/scenes.hpp"
#include "solvers/simulation_state.hpp"
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>

namespace {

using namespace ipg;
using namespace ipg::bench;

constexpr double kBaseDt = 1e-4;

void set_stiffness(SceneDescription& scene, double E) {
  for (MaterialParams& m : scene.materials)
    m.E = E;
  for (MaterialRegion& r : scene.material_regions)
    r.E = E;
}

// "1.2;3.4" (a CSV cell).
std::string join_numbers(const std::vector<double>& values) {
  std::string text;
  for (double v : values)
    text += (text.empty() ? "" : ";") + format_number(v);
  return text;
}

std::string status_of(const RunSummary& s, const BmfGate& gate) {
  if (s.timed_out) return "timeout";
  if (s.diverged) return "diverged";
  return gate.pass ? "ok" : "bmf_fail";
}

int run(const Flags& flags) {
  const std::string scene_name = flags.required("scene");
  const std::string out_dir = flags.required("out");
  const std::vector<Method> methods = parse_methods(flags, {"explicit", "implicit"});
  std::vector<double> ks = parse_list(flags.get("ks", "1,2,4,6,8,10,12,14,16,18,20,40,100,200"), "--ks");
  std::sort(ks.begin(), ks.end());
  // Per integrator (explicit only converges at small k, implicit is slow there).
  std::map<Integrator, std::vector<double>> ks_of;
  for (const auto& [integrator, flag] :
       {std::pair{Integrator::Explicit, "explicit-ks"}, std::pair{Integrator::Implicit, "implicit-ks"}}) {
    ks_of[integrator] = flags.has(flag) ? parse_list(flags.get(flag, ""), std::string("--") + flag) : ks;
    std::sort(ks_of[integrator].begin(), ks_of[integrator].end());
  }
  const int ppc = static_cast<int>(flags.number("ppc", 1));
  const double timeout = flags.number("timeout", 600);
  const bool verbose = flags.has("verbose");
  const int repeats = static_cast<int>(flags.number("repeats", 1));
  if (repeats < 1) throw std::invalid_argument("--repeats must be at least 1");
  SceneDescription base = stability_scene(scene_name, ppc);
  if (flags.has("model")) base.model_path = flags.get("model", "");
  if (flags.has("frames")) base.frame_num = static_cast<int>(flags.number("frames", base.frame_num));
  std::vector<double> stiffnesses = {base.materials.front().E};
  const bool sweeping_E = flags.has("E");
  if (sweeping_E) stiffnesses = parse_list(flags.get("E", ""), "--E");
  if (flags.has("print-cfl-k")) {
    // The explicit integrator's stable step (the CFL estimate) in units of the base step.
    SceneDescription scene = base;
    set_stiffness(scene, stiffnesses.front());
    SimulationState probe(scene);
    std::printf("%s\n", format_number(probe.cfl_dt() / kBaseDt).c_str());
    return 0;
  }

  std::filesystem::create_directories(out_dir);
  std::vector<std::string> columns = {"scene",        "E",         "method",   "k",      "dt",       "status",
                                      "bmf_share",    "max_bmf",   "comd",     "mwrmsd", "comd_ref", "mwrmsd_ref",
                                      "wall_seconds", "steps",     "rejected", "newton", "gmres",    "particles",
                                      "failure",      "wall_runs", "unknowns"};
  columns.insert(columns.end(), phase_column_names().begin(), phase_column_names().end());
  CsvTable runs(out_dir + "/runs.csv", columns);
  CsvTable summary(out_dir + "/summary.csv", {"scene", "E", "method", "k_max", "fail_pct", "measured", "timeouts",
                                              "first_fail_k", "auc_comd", "auc_mwrmsd", "reference_dt"});
  const auto start = std::chrono::steady_clock::now();
  std::size_t runs_per_stiffness = 1;
  for (const Method& method : methods)
    runs_per_stiffness += ks_of[method.integrator].size();
  const int total_runs = static_cast<int>(stiffnesses.size() * runs_per_stiffness);
  int run_index = 0;
  auto announce = [&](const std::string& what) {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::fprintf(stderr, "[sweep] %s: run %d/%d, %.0f s elapsed: %s\n", scene_name.c_str(), ++run_index,
                 total_runs, elapsed, what.c_str());
  };

  for (double E : stiffnesses) {
    SceneDescription scene = base;
    if (sweeping_E) set_stiffness(scene, E);
    validate_scene(scene);
    const std::string e_text = format_number(E);
    // The converged reference: explicit, well inside its stable step.
    double reference_dt = flags.number("reference-dt", 0);
    if (reference_dt <= 0) {
      SimulationState probe(scene);
      reference_dt = std::min(0.5 * kBaseDt, 0.5 * probe.cfl_dt());
    }
    SceneDescription reference_scene = scene;
    apply_method(reference_scene, parse_method("explicit"));
    rescale_time_step(reference_scene, reference_dt);
    announce("reference, explicit dt = " + format_number(reference_dt) + " s, E = " + e_text);
    const RecordedRun reference = run_recorded(reference_scene, 0, verbose);
    if (reference.summary.diverged) {
      std::fprintf(stderr, "[sweep] the reference run failed (%s); skipping E = %s\n",
                   reference.summary.failure.c_str(), e_text.c_str());
      continue;
    }
    runs.add({{"scene", scene_name},
              {"E", e_text},
              {"method", "reference"},
              {"k", format_number(reference_dt / kBaseDt)},
              {"dt", format_number(reference_dt)},
              {"status", "ok"},
              {"wall_seconds", format_number(reference.summary.wall_seconds)},
              {"steps", std::to_string(reference.summary.steps)},
              {"particles", std::to_string(reference.summary.particle_count)}});

    for (const Method& method : methods) {
      Trajectory self_reference; // the method's own smallest-k run
      std::vector<std::pair<double, double>> comd_k, mwrmsd_k;
      int passing = 0, failing = 0, timeouts = 0;
      double k_max = 0, first_fail = 0;
      const std::vector<double>& method_ks = ks_of[method.integrator];
      for (double k : method_ks) {
        SceneDescription s = scene;
        apply_method(s, method);
        rescale_time_step(s, k * kBaseDt);
        announce(method.label + " k = " + format_number(k) + ", E = " + e_text);
        // Timings are the median of `repeats` runs (only of runs that finished: a
        // divergence or timeout is not repeated); the row is the median run's.
        std::vector<RecordedRun> repeated;
        repeated.push_back(run_recorded(s, timeout, verbose));
        while (static_cast<int>(repeated.size()) < repeats && !repeated.front().summary.diverged &&
               !repeated.front().summary.timed_out)
          repeated.push_back(run_recorded(s, timeout, verbose));
        std::vector<double> walls;
        for (const RecordedRun& run : repeated)
          walls.push_back(run.summary.wall_seconds);
        std::sort(repeated.begin(), repeated.end(), [](const RecordedRun& a, const RecordedRun& b) {
          return a.summary.wall_seconds < b.summary.wall_seconds;
        });
        const RecordedRun& r = repeated[repeated.size() / 2];
        const BmfGate gate = bmf_gate(r.summary);
        const std::string status = status_of(r.summary, gate);
        std::map<std::string, std::string> row = {{"scene", scene_name},
                                                  {"E", e_text},
                                                  {"method", method.label},
                                                  {"k", format_number(k)},
                                                  {"dt", format_number(k * kBaseDt)},
                                                  {"status", status},
                                                  {"failure", r.summary.failure}};
        row["wall_runs"] = join_numbers(walls);
        row.merge(cost_columns(r.summary));
        row.merge(phase_columns(r.summary));
        if (status == "timeout") {
          ++timeouts;
        } else {
          row["bmf_share"] = format_number(gate.share_over_half);
          row["max_bmf"] = format_number(gate.max_bmf);
          if (gate.pass) {
            ++passing;
            k_max = std::max(k_max, k);
          } else {
            ++failing;
            if (first_fail == 0) first_fail = k;
          }
        }
        if (status == "ok" || status == "bmf_fail") {
          if (k == method_ks.front()) self_reference = r.frames;
          const Drift versus_reference = drift(r.frames, reference.frames, scene.grid_lim);
          row["comd_ref"] = format_number(versus_reference.comd);
          row["mwrmsd_ref"] = format_number(versus_reference.mwrmsd);
          // No self drift when the method's own smallest-k run was lost.
          if (!self_reference.positions.empty()) {
            const Drift self = drift(r.frames, self_reference, scene.grid_lim);
            row["comd"] = format_number(self.comd);
            row["mwrmsd"] = format_number(self.mwrmsd);
            if (gate.pass) {
              comd_k.emplace_back(k, self.comd);
              mwrmsd_k.emplace_back(k, self.mwrmsd);
            }
          }
        }
        runs.add(row);
        std::fprintf(stderr, "[sweep]   -> %s, %d steps (%d rejected), %.1f s wall, BMF>0.5 share %.3f, %s\n",
                     status.c_str(), r.summary.steps, r.summary.rejected_steps, r.summary.wall_seconds,
                     gate.share_over_half,
                     row["mwrmsd_ref"].empty() ? "" : ("error " + row["mwrmsd_ref"]).c_str());
      }
      const int measured = passing + failing;
      summary.add({{"scene", scene_name},
                   {"E", e_text},
                   {"method", method.label},
                   {"k_max", format_number(k_max)},
                   {"fail_pct", measured ? format_number(100.0 * failing / measured) : ""},
                   {"measured", std::to_string(measured)},
                   {"timeouts", std::to_string(timeouts)},
                   {"first_fail_k", first_fail > 0 ? format_number(first_fail) : ""},
                   {"auc_comd", format_number(normalised_auc(comd_k))},
                   {"auc_mwrmsd", format_number(normalised_auc(mwrmsd_k))},
                   {"reference_dt", format_number(reference_dt)}});
    }
  }
  std::fprintf(stderr, "[sweep] wrote %s/runs.csv and %s/summary.csv\n", out_dir.c_str(), out_dir.c_str());
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  return ipg::bench::tool_main(
      argc, argv,
      {"scene", "out", "method", "ks", "ppc", "frames", "E", "timeout", "reference-dt", "verbose", "print-cfl-k",
       "model", "repeats", "explicit-ks", "implicit-ks"},
      "--scene NAME --out DIR [--model PLY_OR_DIR] [--method SPEC]... [--ks LIST] [--ppc "
      "N] [--frames N] [--E LIST] "
      "[--explicit-ks LIST] [--implicit-ks LIST] [--timeout S] [--reference-dt S] [--repeats N] [--verbose] "
      "[--print-cfl-k]",
      run);
}
