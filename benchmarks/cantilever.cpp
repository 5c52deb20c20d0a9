// A cantilever sagging under gravity to steady state, against Euler-Bernoulli:
//   cantilever --out DIR [--method SPEC]... [--h 0.04,0.02] [--dt 5e-3]
//       [--duration 1.0] [--damping 20]
// Writes DIR/cantilever.csv (tip deflection and error per run) and
// DIR/cantilever_orders.csv (observed order of the error in h).
#include "benchmarks/reference_problems.hpp"
#include <cstdio>
#include <filesystem>

namespace {

using namespace ipg;
using namespace ipg::bench;

int run(const Flags& flags) {
  const std::string out = flags.required("out");
  const std::vector<Method> methods = parse_methods(flags, {"implicit"});
  const std::vector<double> hs = parse_list(flags.get("h", "0.04,0.02"), "--h");
  const std::vector<double> dts = parse_list(flags.get("dt", "5e-3"), "--dt");
  std::filesystem::create_directories(out);
  CsvTable table(out + "/cantilever.csv", {"method", "h", "dt", "status", "tip_deflection", "euler_bernoulli",
                                           "timoshenko", "relative_error", "last_tenth_change", "wall_seconds",
                                           "steps", "rejected", "newton", "gmres", "particles", "unknowns"});
  CsvTable orders(out + "/cantilever_orders.csv", {"method", "dt", "order", "points"});
  for (const Method& method : methods) {
    for (double dt : dts) {
      std::vector<double> h_ok, errors;
      for (double h : hs) {
        CantileverSetup setup;
        setup.method = method;
        setup.h = h;
        setup.dt = dt;
        setup.duration = flags.number("duration", 1.0);
        setup.damping_rate = flags.number("damping", 20.0);
        std::fprintf(stderr, "[cantilever] %s h = %g dt = %g\n", method.label.c_str(), h, dt);
        const CantileverResult r = run_cantilever(setup);
        const bool ok = !r.summary.diverged;
        std::map<std::string, std::string> row = {{"method", method.label},
                                                  {"h", format_number(h)},
                                                  {"dt", format_number(dt)},
                                                  {"status", ok ? "ok" : "diverged"},
                                                  {"euler_bernoulli", format_number(r.euler_bernoulli)},
                                                  {"timoshenko", format_number(r.timoshenko)}};
        row.merge(cost_columns(r.summary));
        if (ok) {
          row["tip_deflection"] = format_number(r.tip_deflection);
          row["relative_error"] = format_number(r.relative_error);
          row["last_tenth_change"] = format_number(r.last_tenth_change);
          h_ok.push_back(h);
          errors.push_back(r.relative_error);
        }
        table.add(row);
        std::fprintf(stderr, "[cantilever]   tip %.4g m, Euler-Bernoulli %.4g m, error %.3g, %.1f s\n",
                     r.tip_deflection, r.euler_bernoulli, r.relative_error, r.summary.wall_seconds);
      }
      orders.add({{"method", method.label},
                  {"dt", format_number(dt)},
                  {"order", format_number(fitted_order(h_ok, errors))},
                  {"points", std::to_string(h_ok.size())}});
    }
  }
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  return ipg::bench::tool_main(
      argc, argv, {"out", "method", "h", "dt", "duration", "damping"},
      "--out DIR [--method SPEC]... [--h LIST] [--dt LIST] [--duration S] [--damping RATE]", run);
}
