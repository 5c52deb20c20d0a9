#!/usr/bin/env bash
# One fuzz target for SECONDS (ctest label `fuzz`): first every committed regression
# input of fuzz/regressions/TARGET (each must pass), then libFuzzer from the seed corpus
# fuzz/corpus/TARGET (copied: the committed corpus is not changed). A finding fails the
# test and is kept in BUILD-fuzz/findings/TARGET; turn it into a regression input.
#   scripts/run_fuzz.sh TARGET SECONDS
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${IPG_BUILD_DIR:-$ROOT/build}"
target="$1" seconds="$2"
binary="$BUILD-fuzz/fuzz_$target"
[[ -x "$binary" ]] || { echo "run_fuzz: $binary is missing (scripts/build_checks.sh builds it)" >&2; exit 1; }
findings="$BUILD-fuzz/findings/$target"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
rm -rf "$findings" && mkdir -p "$findings" # this run's findings only
if compgen -G "$ROOT/fuzz/regressions/$target/*" >/dev/null; then
  "$binary" -rss_limit_mb=2048 "$ROOT/fuzz/regressions/$target"/* 2>&1 | tail -n 2
fi
cp -r "$ROOT/fuzz/corpus/$target" "$work/seeds"
mkdir "$work/corpus"
"$binary" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
  -artifact_prefix="$findings/" "$work/corpus" "$work/seeds" 2>&1 | grep -E "^(Done|stat::number_of_executed_units|#[0-9]+ +DONE)|ERROR|SUMMARY" || true
# libFuzzer exits non-zero on a finding; grep hides that, so look for its artifact.
if compgen -G "$findings/*" >/dev/null; then
  echo "run_fuzz: $target found inputs that crash: $findings" >&2
  exit 1
fi
echo "run_fuzz: $target: no finding in $seconds s"
