#!/usr/bin/env bash
# The runner on several MPI ranks against one rank, and resumed across rank counts.
#
#   mpi_runs.sh MPIEXEC IPG_SIM COMPARE_FRAMES SCENE.json WORK_DIR
#
# 1. The scene on 1, 2 and 4 ranks (and on 4 with "decomposition": "bisection"): every
#    frame of the 2- and 4-rank runs within 1e-10 (relative, max over particles) of the
#    1-rank run's.
# 2. A 4-rank run stopped after frame 2 (its checkpoint), resumed on 1 rank to the end;
#    and a 1-rank run stopped after frame 2, resumed on 2 ranks: every frame within 1e-10
#    of the uninterrupted 1-rank run's.
set -euo pipefail
mpiexec=$1 sim=$2 compare=$3 scene=$4 work=$5
# Root may run Open MPI here (CI does); 4 ranks on fewer cores share them.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OMP_PROC_BIND=false
ranks() { "$mpiexec" --oversubscribe --bind-to none -np "$1" "${@:2}"; }
tolerance=1e-10

rm -rf "$work"
mkdir -p "$work"
for n in 1 2 4; do
  start=$(date +%s.%N)
  ranks "$n" "$sim" "$scene" --out "$work/ranks_$n" --quiet >"$work/ranks_$n.log" 2>&1 ||
    { cat "$work/ranks_$n.log"; exit 1; }
  echo "$n ranks: $(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s, $(grep -o '"migrated_particles": [0-9]*' "$work/ranks_$n/summary.json" || echo 'no migration')"
done
frames=$(ls "$work/ranks_1/frames" | wc -l)
check() { # check LABEL DIR: every frame of DIR against the 1-rank run
  local worst=""
  for f in "$work/ranks_1/frames"/*.h5; do
    name=$(basename "$f")
    if ! line=$("$compare" "$2/frames/$name" "$f" "$tolerance"); then
      echo "$1: frame $name differs: $line"
      exit 1
    fi
    worst=$line
  done
  echo "$1: all $frames frames within $tolerance (last: $worst)"
}
check "2 ranks" "$work/ranks_2"
check "4 ranks" "$work/ranks_4"
sed '1a "decomposition": "bisection",' "$scene" >"$work/bisection.json"
ranks 4 "$sim" "$work/bisection.json" --out "$work/bisection_4" --quiet >"$work/bisection_4.log" 2>&1 ||
  { cat "$work/bisection_4.log"; exit 1; }
echo "4 ranks, bisection: $(grep -o '"migrated_particles": [0-9]*' "$work/bisection_4/summary.json")"
check "4 ranks, bisection" "$work/bisection_4"

ranks 4 "$sim" "$scene" --out "$work/resume_4_to_1" --quiet --frames 2 >/dev/null 2>&1
"$sim" "$scene" --out "$work/resume_4_to_1" --quiet --resume >"$work/resume_4_to_1.log" 2>&1
grep -q "resumed from frame 2" "$work/resume_4_to_1.log" || { cat "$work/resume_4_to_1.log"; exit 1; }
check "4 ranks resumed on 1" "$work/resume_4_to_1"

"$sim" "$scene" --out "$work/resume_1_to_2" --quiet --frames 2 >/dev/null 2>&1
ranks 2 "$sim" "$scene" --out "$work/resume_1_to_2" --quiet --resume >"$work/resume_1_to_2.log" 2>&1
grep -q "resumed from frame 2" "$work/resume_1_to_2.log" || { cat "$work/resume_1_to_2.log"; exit 1; }
check "1 rank resumed on 2" "$work/resume_1_to_2"
echo "mpi runs agree"
