// Axial vibration of an elastic bar against the analytic first mode, over grid
// spacings h and Courant numbers c dt / h, for each method:
//   bar_vibration --out DIR [--method SPEC]... [--h 0.1,0.05,0.025]
//       [--courant 8,4,2,1,0.5,0.25] [--ppc 2] [--periods 2]
// Writes DIR/bar.csv (error norms per run), DIR/bar_orders.csv (observed orders in
// time, against the same grid's smallest step, and in space at a fixed Courant
// number, against the analytic solution) and DIR/bar_history/*.csv (q(t)).
#include "benchmarks/reference_problems.hpp"
#include <cmath>
#include <cstdio>
#include <filesystem>

namespace {

using namespace ipg;
using namespace ipg::bench;

// A run that stayed finite but whose modal error exceeds the amplitude itself has
// gained energy: unstable, however finite its numbers (explicit beyond its limit).
std::string bar_status(const BarResult& r) {
  if (r.summary.diverged) return "diverged";
  return r.max_error > 1.0 ? "unstable" : "ok";
}

int run(const Flags& flags) {
  const std::string out = flags.required("out");
  const std::vector<Method> methods = parse_methods(flags, {"explicit", "implicit"});
  const std::vector<double> hs = parse_list(flags.get("h", "0.1,0.05,0.025"), "--h");
  const std::vector<double> courants = parse_list(flags.get("courant", "8,4,2,1,0.5,0.25"), "--courant");
  std::filesystem::create_directories(out + "/bar_history");
  CsvTable table(out + "/bar.csv", {"method", "h", "courant", "dt", "steps_per_period", "status", "max_error",
                                    "rms_error", "period_error", "time_error", "wall_seconds", "steps", "rejected",
                                    "newton", "gmres", "particles", "unknowns"});
  CsvTable orders(out + "/bar_orders.csv", {"method", "kind", "fixed", "order", "points"});
  for (std::size_t mi = 0; mi < methods.size(); ++mi) {
    const Method& method = methods[mi];
    std::map<double, std::vector<std::pair<double, double>>> space_errors; // courant -> (h, error)
    for (double h : hs) {
      std::vector<BarResult> results;
      for (double courant : courants) {
        BarSetup setup;
        setup.method = method;
        setup.h = h;
        setup.courant = courant;
        setup.particles_per_cell = static_cast<int>(flags.number("ppc", 2));
        setup.periods = flags.number("periods", 2);
        std::fprintf(stderr, "[bar] %s h = %g courant = %g\n", method.label.c_str(), h, courant);
        results.push_back(run_bar(setup));
        const BarResult& r = results.back();
        char name[128];
        std::snprintf(name, sizeof name, "/bar_history/m%zu_h%g_c%g.csv", mi, h, courant);
        CsvTable history(out + name, {"t", "q", "q_exact"});
        for (const auto& [t, q, exact] : r.history)
          history.add({{"t", format_number(t)}, {"q", format_number(q)}, {"q_exact", format_number(exact)}});
        if (bar_status(r) == "ok") space_errors[courant].emplace_back(h, r.max_error);
      }
      // Temporal error: against the same method on the same grid at the smallest step.
      std::size_t finest = 0;
      for (std::size_t i = 0; i < results.size(); ++i)
        if (results[i].dt < results[finest].dt) finest = i;
      std::vector<double> dts, time_errors;
      for (std::size_t i = 0; i < results.size(); ++i) {
        const BarResult& r = results[i];
        const bool ok = bar_status(r) == "ok";
        std::map<std::string, std::string> row = {{"method", method.label},
                                                  {"h", format_number(h)},
                                                  {"courant", format_number(courants[i])},
                                                  {"dt", format_number(r.dt)},
                                                  {"steps_per_period", format_number(r.period_exact / r.dt)},
                                                  {"status", bar_status(r)}};
        row.merge(cost_columns(r.summary));
        if (ok) {
          row["max_error"] = format_number(r.max_error);
          row["rms_error"] = format_number(r.rms_error);
          if (std::isfinite(r.period_measured))
            row["period_error"] = format_number(r.period_measured / r.period_exact - 1);
          if (i != finest && bar_status(results[finest]) == "ok") {
            const double e = bar_difference(r, results[finest]);
            row["time_error"] = format_number(e);
            dts.push_back(r.dt);
            time_errors.push_back(e);
          }
        }
        table.add(row);
      }
      orders.add({{"method", method.label},
                  {"kind", "time"},
                  {"fixed", "h=" + format_number(h)},
                  {"order", format_number(fitted_order(dts, time_errors))},
                  {"points", std::to_string(dts.size())}});
    }
    for (const auto& [courant, points] : space_errors) {
      std::vector<double> h, e;
      for (const auto& [hi, ei] : points) {
        h.push_back(hi);
        e.push_back(ei);
      }
      orders.add({{"method", method.label},
                  {"kind", "space"},
                  {"fixed", "courant=" + format_number(courant)},
                  {"order", format_number(fitted_order(h, e))},
                  {"points", std::to_string(h.size())}});
    }
  }
  std::fprintf(stderr, "[bar] wrote %s/bar.csv, %s/bar_orders.csv\n", out.c_str(), out.c_str());
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  return ipg::bench::tool_main(argc, argv, {"out", "method", "h", "courant", "ppc", "periods"},
                               "--out DIR [--method SPEC]... [--h LIST] [--courant LIST] [--ppc N] [--periods P]",
                               run);
}
