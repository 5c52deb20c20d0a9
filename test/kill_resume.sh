#!/usr/bin/env bash
# Kills a run with SIGKILL, resumes it with --resume, and requires every frame to be
# byte-identical to an uninterrupted run's. The kills alternate between three moments:
# while a frame file is being written (its .tmp exists), while a checkpoint is being
# written, and at a random time (mostly inside a step or a solve). Every third
# repetition is killed a second time during its resume.
#
#   kill_resume.sh IPG_SIM SCENE.json WORK_DIR REPETITIONS [ipg-sim flags...]

set -euo pipefail
sim=$1 scene=$2 work=$3 repetitions=$4
shift 4
flags=("$@")
RANDOM=20261218 # the same kill times on every run of the test

rm -rf "$work"
mkdir -p "$work"
start=$(date +%s.%N)
"$sim" "$scene" --out "$work/reference" --quiet "${flags[@]}" >/dev/null
reference_seconds=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')
frames=$(ls "$work/reference/frames" | wc -l)

# Waits until PATTERN names a file (or the run has ended), then kills the run.
kill_when() {
  local pid=$1 pattern=$2
  while kill -0 "$pid" 2>/dev/null; do
    if compgen -G "$pattern" >/dev/null; then
      kill -9 "$pid" 2>/dev/null || true
      return 0
    fi
  done
  return 1
}

kill_after() {
  local pid=$1 seconds=$2
  sleep "$seconds"
  kill -9 "$pid" 2>/dev/null || true
}

random_delay() { # uniform in [0.1, 0.9] x the reference run's time
  awk -v t="$reference_seconds" -v r="$RANDOM" 'BEGIN { printf "%.3f\n", t * (0.1 + 0.8 * r / 32767) }'
}

# Every frame file under its final name in DIR is complete: it equals the
# reference's.
check_intact() {
  local dir=$1 f
  for f in "$dir"/frames/frame_*.h5; do
    [ -e "$f" ] || continue
    cmp -s "$f" "$work/reference/frames/$(basename "$f")" || {
      echo "FAIL: $f differs from the uninterrupted run's"
      exit 1
    }
  done
}

killed_writing_frame=0 killed_writing_checkpoint=0 killed_random=0 killed_twice=0 missed=0
for ((rep = 1; rep <= repetitions; ++rep)); do
  dir="$work/run$rep"
  "$sim" "$scene" --out "$dir" --quiet "${flags[@]}" >/dev/null 2>&1 &
  pid=$!
  case $((rep % 3)) in
  0) kill_when "$pid" "$dir/frames/*.tmp" && ((++killed_writing_frame)) || ((++missed)) ;;
  1) kill_when "$pid" "$dir/checkpoints/*.tmp" && ((++killed_writing_checkpoint)) || ((++missed)) ;;
  2) kill_after "$pid" "$(random_delay)" && ((++killed_random)) ;;
  esac
  wait "$pid" 2>/dev/null || true
  check_intact "$dir"
  if ((rep % 3 == 0)); then
    "$sim" "$scene" --out "$dir" --quiet --resume "${flags[@]}" >/dev/null 2>&1 &
    pid=$!
    kill_after "$pid" "$(random_delay)"
    wait "$pid" 2>/dev/null || true
    check_intact "$dir"
    ((++killed_twice))
  fi
  "$sim" "$scene" --out "$dir" --quiet --resume "${flags[@]}" >"$dir.log" 2>&1 || {
    echo "FAIL: the resumed run failed:"
    cat "$dir.log"
    exit 1
  }
  for f in "$work"/reference/frames/*.h5; do
    cmp -s "$f" "$dir/frames/$(basename "$f")" || {
      echo "FAIL: repetition $rep: $(basename "$f") differs after --resume"
      exit 1
    }
  done
  cmp -s <(cut -d, -f1-9,11 "$work/reference/steps.csv") <(cut -d, -f1-9,11 "$dir/steps.csv") || {
    echo "FAIL: repetition $rep: steps.csv differs after --resume"
    exit 1
  }
  if find "$dir" -name '*.tmp' | grep -q .; then
    echo "FAIL: repetition $rep left temporary files"
    exit 1
  fi
  rm -rf "$dir"
done
echo "kill-resume: $repetitions repetitions ($killed_writing_frame killed while writing a frame," \
  "$killed_writing_checkpoint while writing a checkpoint, $killed_random at a random moment," \
  "$killed_twice killed again while resuming, $missed ran out before the kill):" \
  "all $frames frames identical to the uninterrupted run's"
