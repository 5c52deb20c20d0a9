#!/usr/bin/env bash
# Stops a run after each frame k in turn (--frames k) and resumes it to the end: the
# frames must be byte-identical to the uninterrupted run's from every k.
#
#   resume_every_frame.sh IPG_SIM SCENE.json WORK_DIR [ipg-sim flags...]
set -euo pipefail
sim=$1 scene=$2 work=$3
shift 3
flags=("$@")
rm -rf "$work"
"$sim" "$scene" --out "$work/reference" --quiet "${flags[@]}" >/dev/null
frames=$(($(ls "$work/reference/frames" | wc -l) - 1))
for ((k = 1; k < frames; ++k)); do
  dir="$work/from$k"
  "$sim" "$scene" --out "$dir" --quiet --frames "$k" "${flags[@]}" >/dev/null
  "$sim" "$scene" --out "$dir" --quiet --resume "${flags[@]}" >/dev/null
  for f in "$work"/reference/frames/*.h5; do
    cmp -s "$f" "$dir/frames/$(basename "$f")" || { echo "FAIL: resumed from frame $k, $(basename "$f") differs"; exit 1; }
  done
  rm -rf "$dir"
done
echo "resumed from each of frames 1-$((frames - 1)): all $((frames + 1)) frames identical every time"
