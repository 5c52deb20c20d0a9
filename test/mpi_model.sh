#!/usr/bin/env bash
# A 3DGS model scene on 2 MPI ranks (rank 0 alone loads the model; frames and PLY are
# written from the gathered particles) against the same scene's 1-rank run.
#   mpi_model.sh MPIEXEC IPG_SIM COMPARE_FRAMES MODEL.ply SCENE.json ONE_RANK_DIR WORK_DIR
set -euo pipefail
mpiexec=$1 sim=$2 compare=$3 model=$4 scene=$5 one=$6 work=$7
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OMP_PROC_BIND=false
rm -rf "$work"
"$mpiexec" --oversubscribe --bind-to none -np 2 "$sim" --model "$model" "$scene" --out "$work" \
  --integrator explicit --frames 1 --quiet
"$compare" "$work/frames/frame_000001.h5" "$one/frames/frame_000001.h5" 1e-10
for f in frame_000000.ply frame_000001.ply; do
  [ "$(stat -c %s "$work/ply/$f")" = "$(stat -c %s "$one/ply/$f")" ] || { echo "ply/$f differs in size"; exit 1; }
done
cmp -s "$work/ply/frame_000000.ply" "$one/ply/frame_000000.ply" || { echo "ply/frame_000000.ply differs"; exit 1; }
echo "model on 2 ranks agrees"
