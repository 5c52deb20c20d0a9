#!/usr/bin/env bash
# A run whose output outgrows a file-size limit (ulimit -f, like a full disk) stops
# with a message naming the file, exits 1, and leaves only complete frames: each frame
# file present equals the unlimited run's, and no temporary is left behind.
#
#   disk_full.sh IPG_SIM SCENE.json WORK_DIR
set -euo pipefail
sim=$1 scene=$2 work=$3
rm -rf "$work"
mkdir -p "$work"
"$sim" "$scene" --out "$work/reference" --quiet >/dev/null
frame_bytes=$(stat -c %s "$work/reference/frames/frame_000001.h5")
checkpoint_bytes=$(stat -c %s "$(ls "$work"/reference/checkpoints/*.h5 | head -1)")
[ "$checkpoint_bytes" -gt $((frame_bytes + 2048)) ] || { echo "FAIL: the test needs checkpoints larger than frames"; exit 1; }
status=0
# The limit is per file: between a frame's size and a checkpoint's, frames 0 and 1 fit
# and the first checkpoint does not.
(ulimit -f $(((frame_bytes + checkpoint_bytes) / 2048)) && exec "$sim" "$scene" --out "$work/limited" --quiet) \
  >"$work/limited.log" 2>&1 || status=$?
cat "$work/limited.log"
[ "$status" = 1 ] || { echo "FAIL: exit status $status, expected 1"; exit 1; }
grep -q "could not be written.*File too large" "$work/limited.log" || { echo "FAIL: no message naming the error"; exit 1; }
if find "$work/limited" -name '*.tmp' | grep -q .; then echo "FAIL: a temporary was left behind"; exit 1; fi
written=0
for f in "$work"/limited/frames/frame_*.h5; do
  [ -e "$f" ] || continue
  cmp -s "$f" "$work/reference/frames/$(basename "$f")" || { echo "FAIL: $f is not the complete frame"; exit 1; }
  written=$((written + 1))
done
[ "$written" -ge 1 ] || { echo "FAIL: not even frame 0 was written"; exit 1; }
echo "disk full: stopped with a message after $written complete frame(s), no partial file"
