#!/usr/bin/env python3
"""Stiff-impulse scene (scenes/stiff_impulse.json): Newton and GMRES iterations and
wall time per step against the step size, for every preconditioner and both
Jacobian products, plus the explicit baseline. Writes
benchmarks/results/implicit_sweep.csv and implicit_sweep.md.

  benchmarks/implicit_sweep.py [--ppc N] [--time T] [--repeats R]
"""
import argparse
import csv
import json
import os
import statistics
import subprocess
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUILD = os.environ.get("IPG_BUILD_DIR", os.path.join(ROOT, "build"))
RUNNER = os.path.join(BUILD, "drivers", "ipg-sim")
OUT = os.path.join(ROOT, "benchmarks", "results")

DTS = [1e-4, 1e-3, 2e-3, 1e-2]
PRECONDITIONERS = ["paper_diagonal", "block_jacobi", "jacobi", "chebyshev", "ilu", "schwarz"]
JVPS = ["exact", "fd"]


def scene_variant(ppc, sim_time, workdir):
    with open(os.path.join(ROOT, "scenes", "stiff_impulse.json")) as f:
        scene = json.load(f)
    for shape in scene["particles"]:
        shape["particles_per_cell"] = ppc
    scene["frame_dt"] = sim_time
    scene["frame_num"] = 1
    path = os.path.join(workdir, "stiff_impulse_ppc%d.json" % ppc)
    with open(path, "w") as f:
        json.dump(scene, f)
    return path


def run(scene, out, dt, integrator, preconditioner, jvp, timeout):
    cmd = [RUNNER, scene, "--out", out, "--quiet", "--dt", repr(dt), "--integrator", integrator]
    if preconditioner:
        cmd += ["--preconditioner", preconditioner, "--jvp", jvp]
    env = dict(os.environ, OMP_PROC_BIND="false")
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    summary["exit_code"] = proc.returncode
    return summary


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--ppc", type=int, default=1, help="particles per cell per axis")
    parser.add_argument("--time", type=float, default=0.01, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=1, help="runs per case (median wall time)")
    parser.add_argument("--dts", type=float, nargs="+", default=DTS, help="step sizes to sweep")
    parser.add_argument("--timeout", type=float, default=600, help="seconds before a run is abandoned")
    args = parser.parse_args()
    os.makedirs(OUT, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        scene = scene_variant(args.ppc, args.time, work)
        cases = [("explicit", None, None)] + [("implicit", p, j) for p in PRECONDITIONERS for j in JVPS]
        for dt in args.dts:
            for integrator, pc, jvp in cases:
                walls, summary = [], None
                for r in range(args.repeats):
                    out = os.path.join(work, "run")
                    summary = run(scene, out, dt, integrator, pc, jvp, args.timeout)
                    if summary is None:
                        break
                    walls.append(summary["wall_seconds"])
                if summary is None:
                    print("dt=%g %-8s %-15s %-5s TIMEOUT after %g s" % (dt, integrator, pc or "", jvp or "",
                                                                      args.timeout), flush=True)
                    rows.append({"dt": dt, "integrator": integrator, "preconditioner": pc or "", "jvp": jvp or "",
                                 "particles": 0, "steps": 0, "rejected": 0, "diverged": "timeout",
                                 "newton_per_step": 0, "gmres_per_step": 0, "wall_per_step_ms": 0,
                                 "wall_total_s": args.timeout})
                    continue
                steps = max(summary["steps"], 1)
                row = {
                    "dt": dt, "integrator": integrator, "preconditioner": pc or "", "jvp": jvp or "",
                    "particles": summary["particles"], "steps": summary["steps"],
                    "rejected": summary["rejected_steps"], "diverged": summary["diverged"],
                    "newton_per_step": summary["newton_iterations"] / steps,
                    "gmres_per_step": summary["linear_iterations"] / steps,
                    "wall_per_step_ms": 1e3 * statistics.median(walls) / steps,
                    "wall_total_s": statistics.median(walls),
                }
                rows.append(row)
                print("dt=%g %-8s %-15s %-5s steps=%d rejected=%d diverged=%s newton/step=%.2f gmres/step=%.1f "
                      "ms/step=%.1f" % (dt, integrator, row["preconditioner"], row["jvp"], row["steps"],
                                        row["rejected"], row["diverged"], row["newton_per_step"],
                                        row["gmres_per_step"], row["wall_per_step_ms"]), flush=True)
    with open(os.path.join(OUT, "implicit_sweep.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        writer.writeheader()
        writer.writerows(rows)
    with open(os.path.join(OUT, "implicit_sweep.md"), "w") as f:
        f.write("Stiff impulse (E = 2e6), %d particles, %.3g s simulated, median of %d run(s)\n\n"
                % (max(r["particles"] for r in rows), args.time, args.repeats))
        f.write("| dt | integrator | preconditioner | jvp | steps | rejected | Newton/step | GMRES/step | ms/step |\n")
        f.write("|---|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            status = {True: " (diverged)", "timeout": " (timeout)"}.get(r["diverged"], "")
            f.write("| %g | %s%s | %s | %s | %d | %d | %.2f | %.1f | %.1f |\n"
                    % (r["dt"], r["integrator"], status, r["preconditioner"], r["jvp"], r["steps"], r["rejected"],
                       r["newton_per_step"], r["gmres_per_step"], r["wall_per_step_ms"]))


if __name__ == "__main__":
    main()
