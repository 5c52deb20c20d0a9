#!/usr/bin/env bash
# The benchmark harness. One command per experiment, or all of them:
#   benchmarks/run.sh [all|reference|stability|pareto|stiffness|multigrid|density|spectrum|model|scaling|mpi|render|report]...
# Results (CSV), the markdown summary and PNG plots go to benchmarks/results (or
# $IPG_BENCH_OUT). QUICK=1 runs every experiment at a token size (a smoke test).
# Runs use $THREADS OpenMP threads (default 2); TIMEOUT caps each stability run [s].
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${IPG_BUILD_DIR:-$ROOT/build}"
BIN="$BUILD/benchmarks"
OUT="${IPG_BENCH_OUT:-$ROOT/benchmarks/results}"
THREADS="${THREADS:-2}"
TIMEOUT="${TIMEOUT:-300}"
QUICK="${QUICK:-0}"
REPEATS="${REPEATS:-3}"
export OMP_PROC_BIND=false
[[ -x "$BIN/stability_sweep" ]] || bash "$ROOT/scripts/build.sh"
K=(--kokkos-threads="$THREADS")
quick() { [[ "$QUICK" == 1 ]]; }
log() { echo "[bench $(date +%H:%M:%S)] $*"; }

reference() {
  log "reference problems: bar, cantilever, free fall and spin"
  if quick; then
    "$BIN/bar_vibration" --out "$OUT/reference" --h 0.1,0.05 --courant 4,2 --periods 1 "${K[@]}"
    "$BIN/cantilever" --out "$OUT/reference" --h 0.04 --dt 1e-2 --duration 0.2 "${K[@]}"
    "$BIN/cantilever" --out "$OUT/reference/explicit" --method explicit --h 0.04 --dt 2.5e-5 --duration 0.02 "${K[@]}"
    "$BIN/rigid_motion" --out "$OUT/reference" --method implicit --dt 2e-3,1e-3 --duration 0.05 "${K[@]}"
    "$BIN/rigid_motion" --out "$OUT/reference/explicit" --method explicit --dt 2.5e-4,1.25e-4 --duration 0.05 "${K[@]}"
    return
  fi
  "$BIN/bar_vibration" --out "$OUT/reference" "${K[@]}"
  "$BIN/cantilever" --out "$OUT/reference" --method implicit --h 0.04,0.02 --dt 5e-3 --duration 0.5 \
    --damping 30 "${K[@]}"
  "$BIN/cantilever" --out "$OUT/reference/explicit" --method explicit --h 0.04 --dt 2.5e-5 --duration 0.5 \
    --damping 30 "${K[@]}"
  # Each integrator over the steps it can take (explicit: below its stable step).
  "$BIN/rigid_motion" --out "$OUT/reference" --method implicit --dt 4e-3,2e-3,1e-3,5e-4 --duration 0.25 "${K[@]}"
  "$BIN/rigid_motion" --out "$OUT/reference/explicit" --method explicit --dt 2.5e-4,1.25e-4,6.25e-5 \
    --duration 0.25 "${K[@]}"
}

stability() {
  local ks="1,2,4,6,8,10,12,14,16,18,20,40,100,200" frames=()
  quick && ks="1,20" && frames=(--frames 1)
  for scene in stiff_impulse pillow_drop bread_tear metal_bend sand_collapse foam_bend plasticine_bend \
    snow_collapse fluid_collapse; do
    log "stability protocol: $scene"
    "$BIN/stability_sweep" --scene "$scene" --out "$OUT/stability/$scene" --method explicit --method implicit \
      --ks "$ks" --timeout "$TIMEOUT" "${frames[@]}" "${K[@]}"
  done
}

pareto() {
  # The implicit options as separate curves (the default implicit and explicit
  # curves come from the stability sweep of the same scene).
  local ks="2,5,10,20,50" frames=()
  quick && ks="20" && frames=(--frames 1)
  log "run time against error: implicit options on stiff_impulse"
  "$BIN/stability_sweep" --scene stiff_impulse --out "$OUT/pareto/stiff_impulse" --ks "$ks" --timeout "$TIMEOUT" \
    --method implicit:preconditioner=paper_diagonal --method implicit:preconditioner=chebyshev \
    --method implicit:jvp=fd,preconditioner=chebyshev --method implicit:forcing=constant,linear_tolerance=1e-6 \
    --method implicit:acceleration=carried \
    "${frames[@]}" "${K[@]}"
}

stiffness() {
  local E="1e3,1e4,1e5,1e6,1e7,1e8" frames=(--frames 3)
  quick && E="1e4,1e6" && frames=(--frames 1)
  log "stiffness sweep at dt = 1e-3 on stiff_impulse"
  "$BIN/stability_sweep" --scene stiff_impulse --out "$OUT/stiffness" --ks 10 --E "$E" --timeout "$TIMEOUT" \
    --method explicit --method implicit "${frames[@]}" "${K[@]}"
}

multigrid() {
  # Preconditioners against dt and E (GMRES per Newton and where the time goes).
  local ks="1,5,20,100,200" E="1e4,1e6,1e8" frames=(--frames 1) mg_timeout="${MG_TIMEOUT:-90}"
  local both="implicit:preconditioner=gmg,parameter_file=$ROOT/benchmarks/gmg_both_smoothing.xml"
  local strong="implicit:preconditioner=gmg,parameter_file=$ROOT/benchmarks/gmg_strong_smoothing.xml"
  local pcs=(--method implicit:preconditioner=block_jacobi --method implicit:preconditioner=amg
    --method implicit:preconditioner=gmg --method "$both" --method "$strong")
  quick && ks="1,20" && E="1e4,1e7"
  log "multigrid: Krylov iterations per Newton against k on stiff_impulse"
  "$BIN/stability_sweep" --scene stiff_impulse --out "$OUT/multigrid/k" --ks "$ks" --timeout "$mg_timeout" \
    "${pcs[@]}" "${frames[@]}" "${K[@]}"
  # amg is left out here: its set-up (1-2 s per step on this scene) times out at small k.
  log "multigrid: Krylov iterations per Newton against E at k = 10 on stiff_impulse"
  "$BIN/stability_sweep" --scene stiff_impulse --out "$OUT/multigrid/E" --ks 10 --E "$E" --timeout "$mg_timeout" \
    --method implicit:preconditioner=block_jacobi --method implicit:preconditioner=gmg --method "$both" \
    --method "$strong" "${frames[@]}" "${K[@]}"
  # E = 1e8 (the stiffness sweep's 3 frames): explicit at its own stable step (the CFL
  # estimate) against the default implicit at k = 10 to 100, errors against explicit
  # at half that step.
  local stable_k e8_ks="10,20,50,100"
  quick && e8_ks="10"
  stable_k=$("$BIN/stability_sweep" --scene stiff_impulse --print-cfl-k --E 1e8 --out "$OUT/multigrid/E1e8")
  log "multigrid: E = 1e8, explicit at k = $stable_k (its stable step) against implicit"
  "$BIN/stability_sweep" --scene stiff_impulse --out "$OUT/multigrid/E1e8" --E 1e8 --timeout "$mg_timeout" \
    --explicit-ks "$stable_k" --implicit-ks "$e8_ks" --method explicit --method implicit --frames 3 \
    --repeats "$REPEATS" "${K[@]}"
}

density() {
  # Explicit against implicit (gmg, the default block Jacobi, patch Jacobi) at 1, 2, 3 and 4
  # particles per cell per axis (2k, 16k, 53k, 126k particles; 2 frames). Wall times
  # are medians of $REPEATS runs (finished runs only).
  # Explicit diverges beyond k = 1 here (stability sweep). The timeout must let
  # explicit k = 1 finish at 126k particles.
  # DENSITIES="3 4" reruns some densities only; DENSITY_FINE=0 skips the fine-reference
  # runs (errors only: a change that leaves the solutions alone keeps them current).
  local densities=(${DENSITIES:-1 2 3 4}) explicit_ks="1,20" implicit_ks="20,50,100,200"
  local timeout="${DENSITY_TIMEOUT:-300}" repeats="$REPEATS"
  quick && densities=(1) && implicit_ks="20" && repeats=1
  for ppc in "${densities[@]}"; do
    log "density: explicit against implicit at $ppc particles per cell per axis"
    "$BIN/stability_sweep" --scene stiff_impulse --ppc "$ppc" --out "$OUT/multigrid/density_$ppc" \
      --explicit-ks "$explicit_ks" --implicit-ks "$implicit_ks" --timeout "$timeout" --repeats "$repeats" \
      --method explicit --method implicit:preconditioner=gmg --method implicit:preconditioner=block_jacobi \
      --method implicit:preconditioner=patch_jacobi --frames 2 "${K[@]}"
  done
  # The same runs' errors (one run each: errors only) against an explicit reference at
  # 1/16 of the base step instead of 1/2: the transfers' dissipation grows with the
  # number of steps, so the error against the reference depends on the reference's
  # step (benchmarks/README.md). At 1 and 2 per axis, explicit at 1/8 to 1/2 of the
  # base step too, to show it.
  [ "${DENSITY_FINE:-1}" == 0 ] && return
  for ppc in "${densities[@]}"; do
    local fine_explicit_ks="$explicit_ks"
    [ "$ppc" -le 2 ] && fine_explicit_ks="0.125,0.25,0.5,$explicit_ks"
    log "density: errors against a reference at 1/16 of the base step, $ppc particles per cell per axis"
    "$BIN/stability_sweep" --scene stiff_impulse --ppc "$ppc" --out "$OUT/multigrid/density_fine_$ppc" \
      --reference-dt 6.25e-6 --explicit-ks "$fine_explicit_ks" --implicit-ks "$implicit_ks" --timeout "$timeout" \
      --method explicit --method implicit:preconditioner=gmg --method implicit:preconditioner=block_jacobi \
      --method implicit:preconditioner=patch_jacobi --frames 2 "${K[@]}"
  done
}

spectrum() {
  # Zero-energy modes of the implicit tangent at 1-3 particles per cell per axis: the
  # stiff scene's box alone, at rest under gravity, one step at dt = 1e-3 and 2e-3 s,
  # the multigrid fine matrix (amg's level 0, the same node-block matrix gmg smooths)
  # exported by MueLu (benchmarks/zero_energy_modes.py).
  log "spectrum: zero-energy modes of the tangent against particle density"
  local dir="$OUT/spectrum" py=python3 densities=(1 2 3)
  "$py" -c 'import numpy' 2>/dev/null || py=/usr/bin/python3
  mkdir -p "$dir"
  cat >"$dir/export.xml" <<'XML'
<ParameterList>
  <ParameterList name="MueLu">
    <ParameterList name="export data"><Parameter name="A" type="string" value="{0}"/></ParameterList>
  </ParameterList>
</ParameterList>
XML
  for ppc in "${densities[@]}"; do
    for dt in 0.001 0.002; do
      local run="$dir/ppc_$ppc/dt_$dt"
      mkdir -p "$run"
      "$py" - "$ROOT/scenes/stiff_impulse.json" "$run/scene.json" "$ppc" "$dt" "$dir/export.xml" <<'PY'
import json, sys
source, target, ppc, dt, export = sys.argv[1:]
s = json.load(open(source))
s["particles"] = [{"shape": "box", "center": [1.0, 1.0, 1.0], "half_size": [0.16, 0.16, 0.12],
                   "particles_per_cell": int(ppc)}]
s["boundary_conditions"] = [{"type": "bounding_box"}]
s["additional_material_params"] = []
s["g"] = [0, 0, -9.8]
s["substep_dt"] = s["frame_dt"] = float(dt)
s["frame_num"] = 1
s["implicit"] = {"preconditioner": "amg", "jacobian_product": "matrix_free", "parameter_file": export}
json.dump(s, open(target, "w"), indent=1)
PY
      (cd "$run" && "$BUILD/drivers/ipg-sim" scene.json --out out "${K[@]}" >log.txt 2>&1)
      rm -rf "$run/out"
    done
  done
  "$py" "$ROOT/benchmarks/zero_energy_modes.py" "$dir" "${densities[@]}"
  rm -f "$dir"/ppc_*/dt_*/*.m # large; modes.csv keeps the result
}

scaling() {
  log "scaling: particles x threads, both integrators, implicit kernels, sparse grid (median of $REPEATS)"
  local sizes=(1e4 1e5 1e6) repeats="$REPEATS" grids=(0 128 512)
  quick && sizes=(1e4) && repeats=1 && grids=(0 128)
  mkdir -p "$OUT/scaling"
  local csv="$OUT/scaling/scaling.csv"
  median_of() { # the median row by seconds per step of `repeats` runs of: scaling ARGS...
    local rows=()
    for _ in $(seq "$repeats"); do rows+=("$("$BIN/scaling" "$@")"); done
    printf '%s\n' "${rows[@]}" | sort -t, -k6 -g | sed -n "$(((repeats + 1) / 2))p"
  }
  echo "integrator,particles,threads,steps,dt,seconds_per_step,particle_steps_per_second,newton,gmres,n_grid,grid,active_nodes,peak_rss_mb" >"$csv.tmp"
  for n in "${sizes[@]}"; do
    for integrator in explicit implicit; do
      local steps=20
      [[ $integrator == implicit ]] && steps=5
      [[ $n == 1e6 ]] && steps=$((steps / 5 > 0 ? steps / 5 : 1))
      for t in 1 2; do
        median_of "$n" "$steps" --integrator "$integrator" --kokkos-threads="$t" | tee -a "$csv.tmp"
      done
    done
  done
  # Implicit kernels alone, per particle: the residual, the matrix-free product, the
  # tangent assembly.
  local kernel_n=1e5
  quick && kernel_n=1e4
  for kernel in residual jacobian_product assembly; do
    for t in 1 2; do
      median_of "$kernel_n" 20 --kernel "$kernel" --kokkos-threads="$t" | tee -a "$csv.tmp"
    done
  done
  # The same 1e5-particle body in ever larger grids (same cell size): the sparse grid's
  # cost follows the body; n = 0 is the default grid, 2.5 times the body.
  local grid_n=1e5
  quick && grid_n=1e4
  for g in "${grids[@]}"; do
    median_of "$grid_n" 20 --integrator explicit --n-grid "$g" --kokkos-threads=2 | tee -a "$csv.tmp"
  done
  median_of "$grid_n" 20 --integrator explicit --n-grid 128 --grid dense --kokkos-threads=2 | tee -a "$csv.tmp"
  mv "$csv.tmp" "$csv"
  # Memory bandwidth, for the fraction of it the kernels reach.
  local stream="$OUT/scaling/stream.csv" elements=33554432
  quick && elements=4194304
  echo "threads,elements,best_seconds,triad_gb_per_s" >"$stream.tmp"
  for t in 1 2; do "$BIN/stream_triad" "$elements" --kokkos-threads="$t" | tee -a "$stream.tmp"; done
  mv "$stream.tmp" "$stream"
}

mpi() {
  # Strong scaling over MPI ranks x threads, interleaved, medians: the explicit
  # 1e6-particle cube (the scaling benchmark's) and the implicit one at 1e5 particles
  # (block Jacobi, dt = 1e-2 s, about 7 explicit CFL steps). Ranks are bound one per core
  # (with --bind-to none every rank's OpenMP would pin its thread to the first core); one
  # rank runs without mpiexec, as a user would.
  log "mpi: ranks x threads, explicit 1e6 and implicit 1e5 particles (median of $REPEATS)"
  local repeats="$REPEATS"
  local -a cases=("explicit 1e6 4 --dt 1e-4" "implicit 1e5 3 --dt 1e-2")
  quick && repeats=1 && cases=("explicit 1e5 10 --dt 1e-4" "implicit 2e4 2 --dt 1e-2")
  mkdir -p "$OUT/mpi"
  local csv="$OUT/mpi/mpi_scaling.csv" raw="$OUT/mpi/raw.csv"
  : >"$raw"
  for _ in $(seq "$repeats"); do
    for case in "${cases[@]}"; do
      read -r integrator n steps dt_flag dt <<<"$case"
      for config in "1 1" "1 2" "2 1"; do
        read -r ranks threads <<<"$config"
        local -a run=("$BIN/scaling" "$n" "$steps" --integrator "$integrator" "$dt_flag" "$dt" --mpi
          --kokkos-threads="$threads")
        if ((ranks == 1)); then
          "${run[@]}" >>"$raw"
        else
          OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
            mpiexec --bind-to core --map-by core -np "$ranks" "${run[@]}" >>"$raw"
        fi
      done
    done
  done
  echo "integrator,particles,threads,steps,dt,seconds_per_step,particle_steps_per_second,newton,gmres,n_grid,grid,active_nodes,peak_rss_mb,ranks,migrated_particles_per_step,communicated_bytes_per_step" >"$csv.tmp"
  # The median row by seconds per step of each (integrator, ranks, threads).
  for integrator in explicit implicit; do
    for config in "1 1" "1 2" "2 1"; do
      read -r ranks threads <<<"$config"
      awk -F, -v i="$integrator" -v r="$ranks" -v t="$threads" '$1 == i && $14 == r && $3 == t' "$raw" |
        sort -t, -k6 -g | awk -v k="$repeats" 'NR == int((k + 1) / 2)' | tee -a "$csv.tmp"
    done
  done
  mv "$csv.tmp" "$csv"
}

model() {
  # 3DGS models: PLY load/save and particle_filling throughput (1e6 Gaussians), and the
  # ficus scene file unchanged on a generated >= 1e5-Gaussian plant, explicit against
  # implicit (stability protocol, 2 frames; the reference at 5e-5 s, CFL/2 would take
  # 3x longer at this size).
  local count=1000000 plant=100000 ks="1,20,100" frames=(--frames 2) repeats="$REPEATS"
  quick && count=20000 && plant=5000 && ks="1,20" && frames=(--frames 1) && repeats=1
  mkdir -p "$OUT/model"
  log "model: PLY read/write throughput, $count Gaussians (SH degree 3), $repeats runs"
  : >"$OUT/model/ply_throughput.jsonl"
  for _ in $(seq "$repeats"); do
    "$BUILD/benchmarks/ply_load_throughput" --count "$count" >>"$OUT/model/ply_throughput.jsonl"
  done
  log "model: particle_filling of a closed sphere of $count Gaussians, $repeats runs"
  : >"$OUT/model/filling_throughput.jsonl"
  for _ in $(seq "$repeats"); do
    "$BIN/filling_throughput" --count "$count" "${K[@]}" >>"$OUT/model/filling_throughput.jsonl"
  done
  log "model: ficus_physgaussian.json on a generated plant of $plant Gaussians"
  "$BUILD/drivers/ipg-make-model" --shape plant --count "$plant" --sh-degree 3 --out "$OUT/model/plant_model" >/dev/null
  "$BIN/stability_sweep" --scene ficus_physgaussian --model "$OUT/model/plant_model" --out "$OUT/model/ficus" \
    --method explicit --method implicit --ks "$ks" --reference-dt 5e-5 --timeout "$TIMEOUT" "${frames[@]}" "${K[@]}"
  rm -rf "$OUT/model/plant_model" # regenerated from the seed; not a result
}

render() {
  # The splat renderer: a generated 3e5-Gaussian plant (SH degree 3) at 800 x 800 on
  # 1 and 2 threads; each run's median of 5 frames, then the median of $REPEATS runs.
  local count=300000 size=800 repeats="$REPEATS"
  quick && count=20000 && size=200 && repeats=1
  mkdir -p "$OUT/render"
  log "render: $count Gaussians at ${size}x$size, 1 and 2 threads, $repeats runs"
  : >"$OUT/render/render_throughput.jsonl"
  for t in 1 2; do
    for _ in $(seq "$repeats"); do
      "$BIN/render_throughput" --count "$count" --size "$size" --repeats 5 --png "$OUT/render/plant.png" \
        --kokkos-threads="$t" >>"$OUT/render/render_throughput.jsonl"
    done
  done
}

report() {
  log "report: $OUT/SUMMARY.md and PNG plots"
  python3 "$ROOT/benchmarks/report.py" "$OUT"
}

[[ $# -eq 0 ]] && set -- all
for experiment in "$@"; do
  case "$experiment" in
  all) reference && stability && pareto && stiffness && multigrid && density && spectrum && model && scaling && mpi && render && report ;;
  reference | stability | pareto | stiffness | multigrid | density | spectrum | model | scaling | mpi | render | report) "$experiment" ;;
  *) echo "unknown experiment '$experiment' (all reference stability pareto stiffness multigrid density spectrum model scaling mpi render report)" >&2
    exit 2 ;;
  esac
done
