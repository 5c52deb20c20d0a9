// Free fall (exact trajectory) and a spinning body (angular momentum, rotation
// angle) over time steps, for each method:
//   rigid_motion --out DIR [--method SPEC]... [--dt 4e-3,2e-3,1e-3,5e-4,2.5e-4]
//       [--duration 0.4]
// Writes DIR/rigid.csv and DIR/rigid_orders.csv (observed orders in dt).
#include "benchmarks/reference_problems.hpp"
#include <cstdio>
#include <filesystem>

namespace {

using namespace ipg;
using namespace ipg::bench;

int run(const Flags& flags) {
  const std::string out = flags.required("out");
  const std::vector<Method> methods = parse_methods(flags, {"explicit", "implicit"});
  const std::vector<double> dts = parse_list(flags.get("dt", "4e-3,2e-3,1e-3,5e-4,2.5e-4"), "--dt");
  std::filesystem::create_directories(out);
  CsvTable table(out + "/rigid.csv",
                 {"problem", "method", "dt", "status", "com_error", "angular_momentum_drift", "angle_error",
                  "wall_seconds", "steps", "rejected", "newton", "gmres", "particles", "unknowns"});
  CsvTable orders(out + "/rigid_orders.csv", {"problem", "method", "metric", "order", "points"});
  for (const Method& method : methods) {
    for (RigidKind kind : {RigidKind::FreeFall, RigidKind::Spin}) {
      const std::string problem = kind == RigidKind::FreeFall ? "free_fall" : "spin";
      std::vector<double> ok_dts, com, momentum, angle;
      for (double dt : dts) {
        RigidSetup setup;
        setup.kind = kind;
        setup.method = method;
        setup.dt = dt;
        setup.duration = flags.number("duration", 0.4);
        std::fprintf(stderr, "[rigid] %s %s dt = %g\n", problem.c_str(), method.label.c_str(), dt);
        const RigidResult r = run_rigid(setup);
        const bool ok = !r.summary.diverged;
        std::map<std::string, std::string> row = {{"problem", problem},
                                                  {"method", method.label},
                                                  {"dt", format_number(dt)},
                                                  {"status", ok ? "ok" : "diverged"}};
        row.merge(cost_columns(r.summary));
        if (ok) {
          row["com_error"] = format_number(r.com_error);
          ok_dts.push_back(dt);
          com.push_back(r.com_error);
          if (kind == RigidKind::Spin) {
            row["angular_momentum_drift"] = format_number(r.angular_momentum_drift);
            row["angle_error"] = format_number(r.angle_error);
            momentum.push_back(r.angular_momentum_drift);
            angle.push_back(r.angle_error);
          }
        }
        table.add(row);
      }
      auto order_row = [&](const std::string& metric, const std::vector<double>& e) {
        orders.add({{"problem", problem},
                    {"method", method.label},
                    {"metric", metric},
                    {"order", format_number(fitted_order(ok_dts, e))},
                    {"points", std::to_string(e.size())}});
      };
      order_row("com_error", com);
      if (kind == RigidKind::Spin) {
        order_row("angular_momentum_drift", momentum);
        order_row("angle_error", angle);
      }
    }
  }
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  return ipg::bench::tool_main(argc, argv, {"out", "method", "dt", "duration"},
                               "--out DIR [--method SPEC]... [--dt LIST] [--duration S]", run);
}
