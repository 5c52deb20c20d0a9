#!/usr/bin/env bash
# The tests: set up (idempotent), build (the project, then its sanitizer and fuzz
# builds), and run every ctest test (labels unit, cli, perf, sanitize, fuzz).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$ROOT/scripts/build.sh"
bash "$ROOT/scripts/build_checks.sh"
cd "${IPG_BUILD_DIR:-$ROOT/build}"
ctest --output-on-failure "$@"
