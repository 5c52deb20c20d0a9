#!/usr/bin/env bash
# A torn newest checkpoint is skipped with a message and the run resumes from the one
# before it; the frames still equal the uninterrupted run's byte for byte.
#
#   resume_skips_corrupt.sh IPG_SIM SCENE.json WORK_DIR
set -euo pipefail
sim=$1 scene=$2 work=$3
rm -rf "$work"
"$sim" "$scene" --out "$work/reference" --quiet --frames 6 >/dev/null
"$sim" "$scene" --out "$work/run" --quiet --frames 4 >/dev/null
newest="$work/run/checkpoints/checkpoint_000004.h5"
truncate -s $(($(stat -c %s "$newest") / 3)) "$newest"
"$sim" "$scene" --out "$work/run" --frames 6 --resume >"$work/resume.log" 2>&1
grep -q "skipping checkpoint .*checkpoint_000004.h5" "$work/resume.log" || { cat "$work/resume.log"; echo "FAIL: no skip message"; exit 1; }
grep -q "resuming from frame 3" "$work/resume.log" || { cat "$work/resume.log"; echo "FAIL: did not resume from frame 3"; exit 1; }
for f in "$work"/reference/frames/*.h5; do
  cmp -s "$f" "$work/run/frames/$(basename "$f")" || { echo "FAIL: $(basename "$f") differs"; exit 1; }
done
echo "torn checkpoint 4 skipped, resumed from frame 3, all 7 frames identical"
