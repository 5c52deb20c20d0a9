#!/usr/bin/env bash
# A frame that cannot be written on several ranks (its temporary name taken by a
# directory, so the MPI-IO create fails on every rank): the run stops on every rank
# with a message naming the file and exit status 1, frame 0 stays complete, and nothing
# is left under frame 1's name.
#
#   mpi_write_error.sh MPIEXEC IPG_SIM COMPARE_FRAMES SCENE.json WORK_DIR
set -euo pipefail
mpiexec=$1 sim=$2 compare=$3 scene=$4 work=$5
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OMP_PROC_BIND=false
ranks() { "$mpiexec" --oversubscribe --bind-to none -np "$1" "${@:2}"; }
rm -rf "$work"
ranks 2 "$sim" "$scene" --out "$work/reference" --quiet --frames 1 >/dev/null 2>&1
mkdir -p "$work/blocked/frames/frame_000001.h5.tmp"
status=0
ranks 2 "$sim" "$scene" --out "$work/blocked" --quiet >"$work/blocked.log" 2>&1 || status=$?
cat "$work/blocked.log"
[ "$status" = 1 ] || { echo "FAIL: exit status $status, expected 1"; exit 1; }
grep -q "frame 1 could not be written: HDF5 error in '.*frame_000001.h5.tmp': cannot create the file (MPI-IO)" \
  "$work/blocked.log" || { echo "FAIL: no message naming the file"; exit 1; }
[ ! -e "$work/blocked/frames/frame_000001.h5" ] || { echo "FAIL: frame 1 exists"; exit 1; }
"$compare" "$work/blocked/frames/frame_000000.h5" "$work/reference/frames/frame_000000.h5" 0
echo "mpi write error: stopped on every rank with the message, frame 0 intact"
