#!/usr/bin/env bash
# Explicit step throughput for 1e4, 1e5, 1e6 particles with 1 and 2 OpenMP threads;
# the median of REPEATS runs per case. Writes benchmarks/results/explicit_throughput.csv.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${IPG_BUILD_DIR:-$ROOT/build}/benchmarks/explicit_throughput"
OUT="$ROOT/benchmarks/results"
REPEATS="${REPEATS:-3}"
mkdir -p "$OUT"
export OMP_PROC_BIND=false
echo "particles,threads,steps,median_seconds,median_particle_steps_per_second" >"$OUT/explicit_throughput.csv"
for n in 1e4 1e5 1e6; do
  steps=$([[ $n == 1e6 ]] && echo 5 || echo 20)
  for t in 1 2; do
    rows=()
    for r in $(seq "$REPEATS"); do rows+=("$("$BIN" "$n" "$steps" --kokkos-threads="$t")"); done
    # median by throughput
    median=$(printf '%s\n' "${rows[@]}" | sort -t, -k5 -g | sed -n "$(((REPEATS + 1) / 2))p")
    echo "$median" >>"$OUT/explicit_throughput.csv"
    echo "[bench] $median"
  done
done
cat "$OUT/explicit_throughput.csv"
